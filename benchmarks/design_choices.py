"""Which design choices move the closed-loop result (docs/research.md, "Where the paper is not
reproduced"). Each line is the scenario with one change, run in-process (equal to the FMU
co-simulation to 1e-10, see tests/master/test_equivalence.py).

    python benchmarks/design_choices.py [scenario-1|scenario-2] [--stop 31y]
"""
from __future__ import annotations

import argparse
from dataclasses import replace

from cosim.scenarios.durations import parse_duration
from cosim.engine.simulation import simulate
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario


def variants(base):
    ctrl = lambda **kw: base.with_options(overrides={"controller": kw})
    plant = lambda **kw: base.with_options(overrides={"plant": kw})
    p = base.pressure
    yield "as the paper (gains in MPa and days)", base
    yield "W = 1 (the physical demand)", replace(base, weights="ones")
    yield "reference target: initial mean", replace(base, pressure=replace(p, target="initial-mean"))
    yield "gamma10 x 10", ctrl(gamma10=0.552)
    yield "gamma10 / 10", ctrl(gamma10=0.00552)
    yield "gains in hours (K x 24, x 576)", ctrl(gain_time_unit=3600.0)
    yield "gains / 10", ctrl(**{f"K{k}[{i}]": v / 10 for k, v in (("1", 1.5e-2), ("2", 1.1e-4))
                               for i in range(1, 7)})
    yield "l = 0 (linear PI)", ctrl(l=0.0)
    yield "H = 6 h", base.with_options(step=21600.0)
    yield "plant diffusivity / 100", plant(diffusivity=4.4e-2 * 1e6 / 3600 / 100)


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("scenario", nargs="?", default="scenario-1")
    a.add_argument("--stop", default=None)
    args = a.parse_args(argv)
    base = load_scenario(args.scenario)
    if args.stop:
        base = base.with_options(duration=parse_duration(args.stop))
    print(f"{'change':38s} {'e_u max':>8} {'e_u mean':>8} {'SR dev':>7} {'SR mean':>7} "
          f"{'events':>7} {'gap':>6} {'|Q| max':>8}")
    print(f"{'':38s} {'MPa':>8} {'MPa':>8} {'ev/yr':>7} {'ev/yr':>7} {'':>7} {'rel':>6} "
          f"{'m3/s':>8}")
    first = None
    for name, s in variants(base):
        try:
            m = simulate(s, engine="inprocess", record=False).summary
            first = first or m
        except (ScenarioError, FloatingPointError) as exc:
            print(f"{name:38s} refused: {str(exc).split(': ', 2)[-1][:90]}")
            continue
        print(f"{name:38s} {m['pressure_error_max_after_transient_MPa']:8.2f} "
              f"{m['pressure_error_mean_after_transient_MPa']:8.2f} "
              f"{m['sr_deviation_max_after_transient_events_per_yr']:7.2f} "
              f"{m['sr_deviation_mean_after_transient_events_per_yr']:7.2f} "
              f"{m['events']:7.1f} {m['balance_gap_relative']:6.2f} "
              f"{m['well_rate_max_m3_per_s']:8.2f}", flush=True)
    print(f"as the paper: uncontrolled plant over the same years "
          f"{first['events_uncontrolled']:.1f} events; no intervention R* t "
          f"{first['events_background']:.1f}")


if __name__ == "__main__":
    main()
