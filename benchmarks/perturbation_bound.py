"""Measure ||dPsibar/dt||, the perturbation rate the super-twisting gains are tuned for
(K2 = 1.1 C with C a bound on it), in a 31-year in-process run of each scenario given
(default: scenario-1 and the feasible scenarios). See cosim/perturbation.py.

    python benchmarks/perturbation_bound.py [SCENARIO ...] [--stop 31y]
"""
from __future__ import annotations

import argparse
import time

import cosim
from cosim.studies.perturbation import perturbation_rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*",
                    default=["scenario-1", "scenario-1-feasible", "scenario-2-feasible"])
    ap.add_argument("--stop", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="an FMU parameter, e.g. controller.K2[1]=1e-3")
    args = ap.parse_args()
    sets = {k: float(v) for k, v in (a.split("=", 1) for a in args.set)}
    print(f"{'scenario':24} {'C':>9} {'bound (30 d)':>13} {'ratio':>6} "
          f"{'daily p99':>10} {'daily max':>10}  [MPa/d^2]")
    for name in args.scenarios:
        wall = time.perf_counter()
        r = cosim.simulate(name, engine="inprocess", stop=args.stop, set=sets or None)
        p = perturbation_rate(r)
        print(f"{name:24} {p['C_MPa_per_d2']:9.3g} {p['bound_MPa_per_d2']:13.3g} "
              f"{p['bound_MPa_per_d2'] / p['C_MPa_per_d2']:6.2f} "
              f"{p['daily_p99_MPa_per_d2']:10.3g} {p['daily_max_MPa_per_d2']:10.3g}"
              f"  ({time.perf_counter() - wall:.1f} s)")
        print("   by region: " + ", ".join(f"{k} {v:.2g}" for k, v in p["bound_by_region"].items()))


if __name__ == "__main__":
    main()
