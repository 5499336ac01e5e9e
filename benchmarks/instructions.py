"""Instructions per step, counted by valgrind's callgrind: the figures that do not move
with the machine's load. Wall-clock medians on a shared 2-core machine vary by a factor
of two from one run to the next (benchmarks/all.py prints them too); an instruction
count of the same code, inputs and libraries is the same every time, so it is what a
change is judged by.

    python benchmarks/instructions.py [--steps 300] [--fmus fmus]

Counted, each in its own process under ``valgrind --tool=callgrind``, between two marker
calls (``os.getppid`` zeroes the counters, ``os.getpgrp`` dumps them) so that imports,
mesh assembly and instantiation are left out:
  * the pure plant step at level 0 (1 day, one sub-step) and the controller law, without
    and with an active rate limit;
  * the closed loop of scenario 1, in-process and through both FMUs (every exchange,
    the master's bookkeeping included), and their difference: the FMU boundary.
Needs valgrind (Debian: apt install valgrind); about a minute a count.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

DAY = 86400.0
KINDS = ("plant", "law", "law-limited", "inprocess", "fmu")


def child(kind: str, steps: int, fmus: Path) -> None:
    """Run ``steps`` steps of ``kind`` between the markers (inside valgrind)."""
    import numpy as np
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        if kind == "plant":
            from plant_fmu.model import ReservoirModel
            model = ReservoirModel()
            Q = np.full(model.n_wells, -3.0)
            run = [lambda: model.step(Q, DAY)] * steps
        elif kind.startswith("law"):
            from controller_fmu.configure import build_law
            from controller_fmu.law import SampledSuperTwisting
            from cosim.engine import closed_loop
            from cosim.scenarios.reader import load_scenario
            params = closed_loop.prepare(load_scenario("scenario-1")).controller_params
            if kind == "law-limited":
                # every step limited, the demand reachable (see benchmarks/all.py)
                params = dict(params, rate_limit=1, Q_max=0.1)
            c = SampledSuperTwisting(build_law(params))
            sigmas = np.random.default_rng(0).normal(0, 1e5, (steps, 6))
            D = np.array([-1.5])
            c.start(sigmas[0], D)
            run = [lambda s=s: c.step(DAY, s, D) for s in sigmas]
        else:
            _loop(kind, steps, fmus)
            return
        for f in run[:20]:  # warm: factorisations, caches
            f()
        os.getppid()
        for f in run:
            f()
        os.getpgrp()


def _loop(engine: str, steps: int, fmus: Path) -> None:
    from dataclasses import replace

    from cosim.results.observers import Observer
    from cosim.scenarios.reader import load_scenario
    from cosim.engine.simulation import simulate

    class Markers(Observer):
        """Counters over steps 2..steps + 1 (the first step warms the caches)."""

        def on_step(self, k, t, row):
            if k == 1:
                os.getppid()
            elif k == steps + 1:
                os.getpgrp()

    s = replace(load_scenario("scenario-1").with_options(duration=(steps + 1) * DAY),
                spin_up=False)
    simulate(s, engine=engine, fmus=fmus, record=False, observers=[Markers()])


def count(kind: str, steps: int, fmus: Path) -> float:
    """Instructions per step of ``kind``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        "--zero-before=getppid", "--dump-before=getpgrp", sys.executable,
                        __file__, "--child", kind, "--steps", str(steps), "--fmus", str(fmus)],
                       check=True, capture_output=True, cwd=tmp,
                       # no idle BLAS threads: valgrind runs one thread at a time, and
                       # OpenBLAS's spinning workers made a count take minutes
                       env=dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1"))
        dumps = sorted(Path(tmp).glob("callgrind.out.*"))
        if not dumps:
            raise RuntimeError(f"{kind}: no callgrind dump between the markers")
        total = int(re.search(r"^summary: (\d+)", dumps[0].read_text(), re.M).group(1))
    return total / steps


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--steps", type=int, default=300)
    a.add_argument("--fmus", type=Path, default=Path("fmus").resolve())
    a.add_argument("--child", choices=KINDS, help=argparse.SUPPRESS)
    args = a.parse_args(argv)
    if args.child:
        child(args.child, args.steps, args.fmus)
        return
    if not shutil.which("valgrind"):
        print("instructions: valgrind is not installed; skipped")
        return
    from cosim.engine.fmus import build_fmus
    build_fmus(args.fmus)
    n = {}
    for kind in KINDS:
        n[kind] = count(kind, args.steps, args.fmus.resolve())
        print(f"   ({kind}: {n[kind]:.0f})", file=sys.stderr, flush=True)
    k = 1e3
    print(f"instructions a step (callgrind, {args.steps} steps, thousands): plant "
          f"{n['plant'] / k:.0f}; law {n['law'] / k:.0f}, with the rate limit active "
          f"{n['law-limited'] / k:.0f}")
    print(f"   closed loop in-process {n['inprocess'] / k:.0f}, through the FMUs "
          f"{n['fmu'] / k:.0f}: FMU boundary {(n['fmu'] - n['inprocess']) / k:.0f} a step, "
          f"ratio {n['fmu'] / n['inprocess']:.2f}")


if __name__ == "__main__":
    main()
