"""The whole ``cosim run scenario-1`` of this tree against the same command at another
commit, in interleaved pairs: on a machine whose speed drifts by 2x within an hour, only
runs taken side by side compare.

    python benchmarks/run_against.py COMMIT [--repeat 6] [--no-plots]

The other commit is checked out in a temporary git worktree and run from there (its own
code first on the path, its own FMUs, built once before the timing); both runs use the
user's spin-up cache, warmed by one run each first. Prints each pair, the medians, the
median of the pair ratios (this tree / the other) and the ratio of the fastest runs: this
VM's speed flips between two levels about 2x apart from one process to the next, and the
fastest of each tree is the one taken at the same level.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def _command(tree: Path, out: Path, extra=()) -> tuple[list[str], dict]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    return [sys.executable, "-m", "cosim.cli", "run", "--quiet", "--fmus", str(tree / "fmus"),
            "--out", str(out), *extra], env


def _timed(tree: Path, out: Path, extra=()) -> tuple[float, float]:
    """(wall, CPU of the command and its children) [s]."""
    cmd, env = _command(tree, out, extra)
    before = os.times()
    t = time.perf_counter()
    subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True)
    wall, after = time.perf_counter() - t, os.times()
    return wall, (after.children_user - before.children_user
                  + after.children_system - before.children_system)


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("commit")
    a.add_argument("--repeat", type=int, default=6)
    a.add_argument("--no-plots", action="store_true", help="time cosim run --no-plots")
    args = a.parse_args(argv)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, cwd=HERE).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(other), args.commit],
                       check=True, capture_output=True, cwd=HERE)
        try:
            trees = {"this": HERE, "other": other}
            outs = {name: Path(tmp) / f"out-{name}" for name in trees}
            extra = ["--no-plots"] if args.no_plots else []
            for name, tree in trees.items():  # build the FMUs, fill the caches
                _timed(tree, outs[name], extra)
            timed = [(_timed(HERE, outs["this"], extra), _timed(other, outs["other"], extra))
                     for _ in range(args.repeat)]
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)],
                           capture_output=True, cwd=HERE)
    print(f"cosim run scenario-1{' --no-plots' if args.no_plots else ''}, whole process, "
          f"FMUs built, caches warm; {head} (this tree) against {args.commit}, "
          f"{len(timed)} interleaved pairs, load average {os.getloadavg()[0]:.2f}:")
    for (this, this_cpu), (that, that_cpu) in timed:
        print(f"   {this:6.2f} s against {that:6.2f} s wall (CPU {this_cpu:5.2f} against "
              f"{that_cpu:5.2f} s)   ratio {this / that:.2f}")
    for what, i in (("wall", 0), ("CPU", 1)):
        this_min, that_min = min(p[0][i] for p in timed), min(p[1][i] for p in timed)
        print(f"   {what}: medians {statistics.median(p[0][i] for p in timed):.2f} s against "
              f"{statistics.median(p[1][i] for p in timed):.2f} s; median ratio "
              f"{statistics.median(p[0][i] / p[1][i] for p in timed):.2f}; fastest "
              f"{this_min:.2f} against {that_min:.2f} s, ratio {this_min / that_min:.2f}")


if __name__ == "__main__":
    main()
