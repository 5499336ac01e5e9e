"""The whole ``cosim run scenario-1`` of this tree against the same command at another
commit, in interleaved pairs: on a machine whose speed drifts by 2x within an hour, only
runs taken side by side compare.

    python benchmarks/run_against.py COMMIT [--repeat 6] [--no-plots | --sweep]

``--sweep`` times ``cosim sweep scenario-1 --samples 8 --workers 2`` into a new folder
each time instead (the issue's sweep figure), and prints apart Dask's fixed start-up: a
LocalCluster of 2 single-threaded worker processes, a Client on it and their closing
(what a local sweep paid before its workers were forked, cosim.studies.pool, and still
pays where the system cannot fork).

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
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


SWEEP = ["sweep", "scenario-1", "--samples", "8", "--workers", "2"]


def _command(tree: Path, out: Path, extra=()) -> tuple[list[str], dict]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = list(extra) if extra[:1] == ["sweep"] else ["run", *extra]
    return [sys.executable, "-m", "cosim.cli", *command, "--quiet", "--fmus",
            str(tree / "fmus"), "--out", str(out)], env


_DASK_START = """
import time
t = time.perf_counter()
from dask.distributed import Client, LocalCluster
cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
client = Client(cluster)
client.close(); cluster.close()
print(time.perf_counter() - t)
"""


def _dask_start_up(repeat: int) -> list[float]:
    """Dask's fixed cost in a process of its own: import, start and close [s]."""
    return [float(subprocess.run([sys.executable, "-c", _DASK_START], check=True,
                                 capture_output=True, text=True).stdout.split()[-1])
            for _ in range(repeat)]


def _timed(tree: Path, out: Path, extra=()) -> tuple[float, float]:
    """(wall, CPU of the command and its children) [s]."""
    cmd, env = _command(tree, out, extra)
    if extra[:1] == ["sweep"]:
        shutil.rmtree(out, ignore_errors=True)  # a sweep into its own folder resumes it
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
    a.add_argument("--sweep", action="store_true",
                   help="time cosim sweep scenario-1 --samples 8 --workers 2")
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
            extra = SWEEP if args.sweep else ["--no-plots"] if args.no_plots else []
            for name, tree in trees.items():  # build the FMUs, fill the caches
                _timed(tree, outs[name], extra)
            timed = [(_timed(HERE, outs["this"], extra), _timed(other, outs["other"], extra))
                     for _ in range(args.repeat)]
            dask = _dask_start_up(3) if args.sweep else None
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)],
                           capture_output=True, cwd=HERE)
    what = " ".join(SWEEP) if args.sweep else \
        f"run scenario-1{' --no-plots' if args.no_plots else ''}"
    print(f"cosim {what}, whole process, "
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
    if dask:
        print(f"   Dask's fixed start-up (import, a 2-worker LocalCluster and a Client, "
              f"closed), in both: {', '.join(f'{t:.2f}' for t in dask)} s")


if __name__ == "__main__":
    main()
