"""The error norm against the communication step H (acceptance of issue 4): for each
scenario and H = 1 d, 6 h, 1 h, the largest ||sigma|| after the transient and in the
final year, the events, and the distance of the daily pressure outputs to the H = 1 h run.

    python benchmarks/step_study.py [--stop 31y]

Runs in-process (equal to the FMU co-simulation to 1e-10; tests/master/test_equivalence.py).
"""
from __future__ import annotations

import argparse

import numpy as np

from cosim.scenarios.durations import parse_duration
from cosim.engine.simulation import simulate
from cosim.scenarios.reader import load_scenario

STEPS = {"1d": 86400.0, "6h": 21600.0, "1h": 3600.0}


def run(scenario, step):
    r = simulate(scenario, step=step, engine="inprocess")
    days = 86400.0 * np.arange(int(r.time[-1] // 86400.0) + 1)
    y = np.column_stack([np.interp(days, r.time, r[f"plant.y_u[{i + 1}]"]) for i in range(5)])
    return r.summary, y


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--stop", default="31y")
    args = a.parse_args(argv)
    for name in ("scenario-1", "scenario-2"):
        s = load_scenario(name).with_options(duration=parse_duration(args.stop))
        results = {h: run(s, step) for h, step in STEPS.items()}
        fine = results["1h"][1]
        print(f"{name}, {args.stop}")
        print(f"  {'H':>3} {'|sigma| max after 1 yr':>23} {'final year':>11} {'events':>7} "
              f"{'|y_u - y_u(1h)| max':>20}")
        for h, (m, y) in results.items():
            n = min(len(y), len(fine))  # 31 y is not a whole number of days
            d = np.abs(y[:n] - fine[:n]).max() / 1e6
            print(f"  {h:>3} {m['error_norm_max_after_transient_MPa']:19.3f} MPa "
                  f"{m['error_norm_max_final_year_MPa']:7.3f} MPa {m['events']:7.1f} "
                  f"{d:16.4f} MPa", flush=True)


if __name__ == "__main__":
    main()
