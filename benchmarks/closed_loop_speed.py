"""Speed of the closed loop through both FMUs, against the in-process loop of the same
classes, and its cost against the mesh size. Every ratio is measured in this one run.

    python benchmarks/closed_loop_speed.py [--repeat 3] [--max-level 4] [--level-years 1]
                                           [--finest-years 31]

1. Scenario 1, 31 years at H = 1 day (11323 steps), loop only (the spin-up is reported
   apart): the FMU master and the in-process loop, best of ``--repeat``, no files written;
   then the FMU master writing results.csv as ``cosim run`` does.
2. Per-step cost of both loops (the stepping only, not loading and initialising the
   FMUs) for refinement levels 0..max-level over ``--level-years`` from a fresh
   reservoir (the cost of a step does not depend on the state), and the
   growth exponent p of cost ~ elements^p fitted over the levels >= 2 (below that the
   fixed per-step overhead dominates).
3. The 31-year scenario at the finest level through the FMUs (``--finest-years``), from a
   spin-up at 30-day steps.
"""
from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosim.engine.fmus import build_fmus
from cosim.engine.simulation import simulate
from cosim.scenarios.reader import load_scenario

DAY, YEAR = 86400.0, 365.25 * 86400.0


def loop_time(scenario, engine, fmu_dir, out=None, key="wall_time_loop_s") -> float:
    return simulate(scenario, fmus=fmu_dir, engine=engine, record=False).summary[key]


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--repeat", type=int, default=3)
    a.add_argument("--max-level", type=int, default=4)
    a.add_argument("--level-years", type=float, default=1.0)
    a.add_argument("--finest-years", type=float, default=31.0)
    a.add_argument("--fmus", type=Path, default=Path("fmus"))
    args = a.parse_args(argv)
    build_fmus(args.fmus)
    s = load_scenario("scenario-1")

    print(f"1. scenario-1, {s.n_steps} steps of 1 d, loop only (best of {args.repeat})")
    best = {"fmu": np.inf, "inprocess": np.inf}
    for _ in range(args.repeat):
        for engine in best:
            best[engine] = min(best[engine], loop_time(s, engine, args.fmus))
    with tempfile.TemporaryDirectory() as tmp:
        written = loop_time(s, "fmu", args.fmus, Path(tmp))
    f, p = best["fmu"], best["inprocess"]
    print(f"   FMU master        {f:7.3f} s  ({f / s.n_steps * 1e6:6.1f} us/step)")
    print(f"   in-process loop   {p:7.3f} s  ({p / s.n_steps * 1e6:6.1f} us/step)")
    print(f"   ratio FMU / in-process = {f / p:.2f}")
    print(f"   FMU master writing results.csv: {written:.3f} s")

    print(f"2. per-step cost against the mesh, {args.level_years:g} years of H = 1 d")
    fresh = replace(s.with_options(duration=round(args.level_years * 365.25) * DAY),
                    spin_up=False)
    rows = []
    for level in range(args.max_level + 1):
        sl = fresh.with_options(overrides={"plant": {"refinement": float(level)}})
        from cosim.engine.closed_loop import prepare
        from plant_fmu.model import ReservoirModel
        elements = ReservoirModel(prepare(sl).plant_params).disc.mesh.mesh.t.shape[1]
        cost = {e: loop_time(sl, e, args.fmus, key="wall_time_steps_s") / sl.n_steps
                for e in ("fmu", "inprocess")}
        rows.append((level, elements, cost["fmu"], cost["inprocess"]))
        print(f"   level {level}: {elements:7d} elements  FMU {cost['fmu'] * 1e6:9.1f} us/step  "
              f"in-process {cost['inprocess'] * 1e6:9.1f} us/step  ratio "
              f"{cost['fmu'] / cost['inprocess']:.2f}", flush=True)
    fit = [r for r in rows if r[0] >= 2] or rows
    if len(fit) >= 2:
        x = np.log([r[1] for r in fit])
        exponent = np.polyfit(x, np.log([r[2] for r in fit]), 1)[0]
        print(f"   growth exponent (FMU, levels {fit[0][0]}-{fit[-1][0]}): {exponent:.2f}")

    if args.finest_years > 0:
        level = args.max_level
        sf = replace(s.with_options(duration=round(args.finest_years * 365.25) * DAY,
                                    overrides={"plant": {"refinement": float(level)}}),
                     spin_up_step=30 * DAY)
        summary = simulate(sf, fmus=args.fmus, record=False).summary
        print(f"3. scenario-1 at level {level}, {args.finest_years:g} years through the FMUs: "
              f"{summary['wall_time_loop_s']:.1f} s loop + {summary['wall_time_spin_up_s']:.1f} s "
              f"spin-up (30-day steps)")


if __name__ == "__main__":
    main()
