"""Speed-up of cosim sweep with 2 workers against 1 on this machine, and the per-sample
overhead of the distribution against a plain run of the same co-simulation; every figure
from this one run.

    python benchmarks/sweep_speedup.py [--samples 8] [--stop 5y]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from cosim.scenarios.durations import parse_duration
from cosim.engine.fmus import build_fmus
from cosim.engine.simulation import simulate
from cosim.scenarios.reader import load_scenario
from cosim.studies.sweep import factors, sample_scenario, sweep


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--samples", type=int, default=8)
    a.add_argument("--stop", default="5y")
    a.add_argument("--fmus", type=Path, default=Path("fmus"))
    args = a.parse_args(argv)
    build_fmus(args.fmus)
    s = load_scenario("scenario-1").with_options(duration=parse_duration(args.stop))
    plain = []
    for i in range(2):  # the same co-simulations, one after the other in this process
        t = time.perf_counter()
        simulate(sample_scenario(s, factors(s, 0, i)), fmus=args.fmus, record=False,
                 baseline=False)  # as a sample runs
        plain.append(time.perf_counter() - t)
    per_plain = min(plain)
    walls, results = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as out:
            t = time.perf_counter()
            results[workers] = sweep(s, args.samples, 0, Path(out), args.fmus, workers=workers)
            walls[workers] = time.perf_counter() - t
    print(f"scenario-1, {args.stop}, {args.samples} samples")
    print(f"  plain run of one sample (spin-up + loop, in this process): {per_plain:.2f} s")
    for w, wall in walls.items():
        r = results[w]
        inside = [rec["wall_time_s"] for rec in r["records"]]
        compute = r["wall_time_s"]  # from the workers' start to the last result
        fixed = compute * w - sum(inside)
        print(f"  sweep, {w} worker(s): {wall:.2f} s wall ({compute:.2f} s computing, the rest"
              f" the FMU bundle, metrics.csv and the plots), {wall / args.samples:.2f} s per "
              f"sample, overhead {wall / args.samples * w - per_plain:+.2f} s per sample")
        print(f"     a sample on a worker: median {statistics.median(inside):.2f} s, "
              f"{statistics.median(inside) - per_plain:+.2f} s against the plain run (slowest "
              f"{max(inside):.2f} s: a worker's first); the workers' start, the FMU "
              f"transfer and the idle tails {fixed:.2f} worker-s a sweep")
    print(f"  speed-up 2 workers / 1 worker: {walls[1] / walls[2]:.2f}")


if __name__ == "__main__":
    main()
