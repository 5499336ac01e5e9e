"""The optimal-operation table: bound, optimum and gap against the well-rate limit Q_max,
without and with the pressure limits, for a scenario whose demand is physical (W = 1).

    python benchmarks/optimal_table.py [SCENARIO] [--budget 150] [--limits none,30,10,3,1]
                                       [--pressure both|on|off]

Each row is one ``cosim optimise`` computation (cosim.engine.optimise.optimal_operation), not
cached here, so the figures are measured now; it prints the machine, date and commit.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.engine.optimise import optimal_operation  # noqa: E402
from cosim.scenarios.reader import load_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="scenario-1-feasible")
    ap.add_argument("--budget", type=float, default=150.0, help="seconds per optimum")
    ap.add_argument("--limits", default="none,30,10,3,1")
    ap.add_argument("--pressure", choices=["both", "on", "off"], default="both",
                    help="rows without, with, or without and with the pressure limits")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    print(f"# {args.scenario}, {platform.node()} ({platform.processor() or platform.machine()}),"
          f" {datetime.datetime.now():%Y-%m-%d %H:%M}, commit {commit}, budget "
          f"{args.budget:g} s an optimum")
    print("| Q_max [m3/s] | pressure limits | lower bound | optimal schedule | gap | "
          "u min..max [MPa] | wall [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    scenario = load_scenario(args.scenario)
    for limited in {"both": (False, True), "on": (True,), "off": (False,)}[args.pressure]:
        for q in args.limits.split(","):
            q_max = None if q == "none" else float(q)
            s = optimal_operation(scenario, q_max, 30, limited, args.budget).summary
            stop = " (budget)" if s["stopped_by_budget"] else ""
            print(f"| {q} | {'0..35 MPa' if limited else 'none'} | {s['bound']:.1f} "
                  f"({s['bound_kind']}) | {s['optimum']:.1f} | {100 * s['gap_relative']:.1f} % "
                  f"| {s['u_min_MPa']:.1f}..{s['u_max_MPa']:.1f} | {s['wall_time_s']:.0f}"
                  f"{stop} |", flush=True)


if __name__ == "__main__":
    main()
