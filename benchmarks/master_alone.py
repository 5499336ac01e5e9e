"""What the Python master alone costs a step: scenario 1's closed loop (31 years, H = 1 d,
11323 steps) through both FMUs with every fmi2DoStep replaced by an empty C function, so
that what is left is fmpy's ctypes calls, our master, the in-memory recorder and the
metrics. This tree against another commit, each in its own git worktree, interleaved.

    python benchmarks/master_alone.py COMMIT [--repeat 7]

The empty function has fmi2DoStep's signature and is called through ctypes as the real
one is (compiled here with cc). The FMUs are each tree's own, built before the timing.
Prints each pair, the medians [us a step], the median of the pair ratios and the ratio of
the fastest runs (this VM's speed flips between two levels about 2x apart from one
process to the next: the fastest of each tree are taken at the same level).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

EMPTY = "int empty_do_step(void *c, double t, double h, int flag) { return 0; }\n"

LOOP = """
import ctypes, json, sys
try:  # cosim/ as sub-packages (dc55d1c on)
    from cosim.engine import fmu_instance
    from cosim.engine.simulation import simulate
    from cosim.scenarios.reader import load_scenario
except ImportError:  # a commit before it
    from cosim import fmu_instance
    from cosim.scenario import load_scenario
    from cosim.simulation import simulate
empty = ctypes.CDLL(sys.argv[2]).empty_do_step
empty.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
empty.restype = ctypes.c_int
def step(self, t, h):
    if self._do_step is None:
        component = self.fmu.component
        self._do_step = lambda t, h, flag: empty(component, t, h, flag)
    self._do_step(t, h, 1)
fmu_instance.FmuInstance.step = step  # the master before its loop bound its calls
bound = getattr(fmu_instance.FmuInstance, "bound", None)
if bound is not None:
    def bound_empty(self, function, *args):
        if function == "fmi2DoStep":
            component = self.fmu.component
            return lambda t, h, flag: empty(component, t, h, flag)
        return bound(self, function, *args)
    fmu_instance.FmuInstance.bound = bound_empty
s = load_scenario("scenario-1")
r = simulate(s, fmus=sys.argv[1])
print(json.dumps({"us": 1e6 * r.summary["wall_time_steps_s"] / s.n_steps}))
"""


def _per_step(tree: Path, library: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", LOOP, str(tree / "fmus"), str(library)],
                         cwd=tree, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.splitlines()[-1])["us"]


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("commit")
    a.add_argument("--repeat", type=int, default=7)
    args = a.parse_args(argv)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, cwd=HERE).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "empty.c").write_text(EMPTY)
        library = tmp / "empty.so"
        subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(library),
                        str(tmp / "empty.c")], check=True)
        other = tmp / "other"
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(other), args.commit],
                       check=True, capture_output=True, cwd=HERE)
        try:
            trees = {"this": HERE, "other": other}
            for tree in trees.values():  # build the FMUs, fill the spin-up cache
                subprocess.run([sys.executable, "-m", "cosim.cli", "build", "--out",
                                str(tree / "fmus")], cwd=tree, check=True, capture_output=True,
                               env=dict(os.environ, PYTHONPATH=str(tree)))
                _per_step(tree, library)
            pairs = []
            for i in range(args.repeat):
                this, that = _per_step(HERE, library), _per_step(other, library)
                pairs.append((this, that))
                print(f"pair {i + 1}: this {this:.2f} us, {args.commit} {that:.2f} us "
                      f"({this / that:.3f})", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)],
                           capture_output=True, cwd=HERE)
    this = statistics.median(p[0] for p in pairs)
    that = statistics.median(p[1] for p in pairs)
    ratio = statistics.median(p[0] / p[1] for p in pairs)
    fastest = (min(p[0] for p in pairs), min(p[1] for p in pairs))
    load = os.getloadavg()
    print(f"\nthe master alone (empty fmi2DoStep), scenario 1, 31 y, H = 1 d: "
          f"{head} {this:.2f} us a step, {args.commit} {that:.2f} us; ratio {ratio:.3f} "
          f"(median of {args.repeat} pairs); fastest {fastest[0]:.2f} against "
          f"{fastest[1]:.2f} us, ratio {fastest[0] / fastest[1]:.3f} (load average "
          f"{load[0]:.2f})")


if __name__ == "__main__":
    main()
