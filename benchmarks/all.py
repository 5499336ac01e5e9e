"""Every speed figure the docs quote, measured in one run on this machine, with the
machine, the date and the commit printed first. Medians of ``--repeat`` interleaved runs.

    python benchmarks/all.py [--repeat 5] [--quick] [--instructions] [--fmus fmus]
                             [--page docs/benchmarks.md]

1. ``cosim run scenario-1`` as a user runs it (a subprocess; FMUs built, the spin-up
   cache warm), whole process, and the phases of one run from its summary;
2. the pure plant step at level 0, the controller law without and with an active rate
   limit, the closed loop in-process and through the FMUs (us a step), and the FMU
   boundary's cost a step (the difference), and the boundary's floor with pythonfmu
   (``benchmarks/boundary_floor.py``: two FMUs whose slaves do nothing);
3. the per-step cost at refinement levels 2..4 and the growth exponent, quiet and with a
   second CPU-bound process (another ``cosim run`` in a loop) on the other core;
4. the steps in C against numpy and against the commit before them
   (``benchmarks/native_step.py``: the kernels alone, the closed loop through the FMUs
   and in a C host), the monolithic BDF comparison (``benchmarks/monolithic_bdf.py``,
   3 years) and the sweep speed-up on 2 workers (``benchmarks/sweep_speedup.py``) unless
   ``--quick``;
   with ``--instructions``, instructions a step under valgrind
   (``benchmarks/instructions.py``): the figures that do not move with the load.

``--page FILE`` also writes what it printed as a markdown page (``docs/benchmarks.md``,
the page the docs cite for speed): generated, never edited by hand.
"""
from __future__ import annotations

import argparse
import datetime as dt
import io
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
DAY = 86400.0


def header() -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=HERE).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True,
                           cwd=HERE).stdout.strip()
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor())
    print(f"# benchmarks/all.py, {dt.datetime.now().isoformat(timespec='seconds')}, commit "
          f"{commit}{' (with uncommitted changes)' if dirty else ''}")
    print(f"# {os.cpu_count()} cores, {cpu}, Python {platform.python_version()}, numpy "
          f"{np.__version__}, OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '-')}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def per_call(f, n: int) -> float:
    f()
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n


def median(f, repeat: int) -> float:
    return statistics.median(f() for _ in range(repeat))


def whole_run(fmus: Path, repeat: int) -> None:
    import json
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "cosim.cli", "run", "--quiet", "--fmus", str(fmus),
               "--out", tmp]
        subprocess.run(cmd, check=True, capture_output=True)  # builds, fills the cache

        def once(*extra):
            t = time.perf_counter()
            subprocess.run(cmd + list(extra), check=True, capture_output=True)
            return time.perf_counter() - t
        pairs = [(once(), once("--no-plots")) for _ in range(repeat)]  # interleaved
        s = json.loads((Path(tmp) / "summary.json").read_text())
    walls = [p[0] for p in pairs]
    print(f"1. cosim run scenario-1 (31 y, H = 1 d, FMUs built, cache warm): median "
          f"{statistics.median(walls):.2f} s of {repeat} (min {min(walls):.2f}); with "
          f"--no-plots {statistics.median(p[1] for p in pairs):.2f} s")
    print(f"   last run's phases: loop {s['wall_time_loop_s']:.2f} s (results.csv written "
          f"beside it), spin-up {s['wall_time_spin_up_s']:.2f} s (0 on a cache hit); the "
          f"rest is start-up (imports, the FMUs) and the plots")


def step_costs(fmus: Path, repeat: int) -> None:
    from controller_fmu.configure import build_law
    from controller_fmu.law import SampledSuperTwisting
    from cosim.engine import closed_loop
    from cosim.scenarios.reader import load_scenario
    from cosim.engine.simulation import simulate
    from plant_fmu.model import ReservoirModel
    from reservoir.parameters import PlantParameters
    from threadpoolctl import threadpool_limits
    model = ReservoirModel(PlantParameters())
    Q = np.full(model.n_wells, -3.0)
    setup = closed_loop.prepare(load_scenario("scenario-1"))
    rng = np.random.default_rng(0)
    sigmas = rng.normal(0, 1e5, (64, setup.W.shape[1] and 6))
    D = np.array([-1.5])

    def law_cost(params):
        c = SampledSuperTwisting(build_law(params))
        c.start(sigmas[0], D)
        k, active = iter(range(10**9)), []
        cost = median(lambda: per_call(
            lambda: active.append(c.step(DAY, sigmas[next(k) % 64], D).active), 3000), repeat)
        return cost, np.mean(active)
    with threadpool_limits(limits=1, user_api="blas"):  # as simulate() runs them
        plant = median(lambda: per_call(lambda: model.step(Q, DAY), 5000), repeat)
        free, _ = law_cost(setup.controller_params)
        # Q_max = 0.1 m3/s limits every step and still reaches the demand (0.1 ||W||_1 =
        # 2.9 > 1.5); Q_max = 1 (before 2026-12-17) limited only 44 % of them
        limited, active = law_cost(dict(setup.controller_params, rate_limit=1, Q_max=0.1))
    s = replace(load_scenario("scenario-1").with_options(duration=2 * 365.25 * DAY),
                spin_up=False)
    def per_step(engine):
        return simulate(s, engine=engine, fmus=fmus, record=False) \
            .summary["wall_time_steps_s"] / s.n_steps
    # interleaved, so that a slow spell of the machine hits both engines
    pairs = [(per_step("inprocess"), per_step("fmu")) for _ in range(repeat)]
    loop = {"inprocess": statistics.median(p[0] for p in pairs),
            "fmu": statistics.median(p[1] for p in pairs)}
    ratio = statistics.median(f / i for i, f in pairs)
    print(f"2. level 0, us a step (median of {repeat}): plant {plant * 1e6:.1f}; law "
          f"{free * 1e6:.1f}, with the rate limit active {limited * 1e6:.1f} (on {active:.0%} of "
          f"the steps)")
    gap = (loop["fmu"] - loop["inprocess"]) * 1e6
    # since the FMUs step in C (their kernels), the loop through them is the faster one
    print(f"   closed loop in-process (numpy) {loop['inprocess'] * 1e6:.1f}, through the FMUs "
          f"{loop['fmu'] * 1e6:.1f}: "
          + (f"FMU boundary {gap:.1f} a step" if gap >= 0 else
             f"the FMUs {-gap:.1f} a step faster (their steps run in C)")
          + f", ratio {ratio:.2f} (median of the interleaved pairs)")
    floor = subprocess.run([sys.executable, str(HERE / "boundary_floor.py"), "--repeat",
                            str(repeat), "--fmus", str(fmus)], capture_output=True, text=True)
    print("   python benchmarks/boundary_floor.py: " +
          (floor.stdout or floor.stderr).strip().replace("\n", "\n   "))


def scaling(fmus: Path, levels, loaded: bool) -> None:
    from cosim.scenarios.reader import load_scenario
    from cosim.engine.simulation import simulate
    from plant_fmu.model import ReservoirModel
    from reservoir.parameters import PlantParameters
    load = None
    if loaded:
        loop = (f"import subprocess, sys\nwhile True: subprocess.run([sys.executable, '-m', "
                f"'cosim.cli', 'run', '--quiet', '--no-plots', '--fmus', {str(fmus)!r}, "
                f"'--out', {tempfile.mkdtemp()!r}])")
        load = subprocess.Popen([sys.executable, "-c", loop], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(3)
    try:
        rows = []
        for level in levels:
            s = replace(load_scenario("scenario-1").with_options(
                duration=60 * DAY, overrides={"plant": {"refinement": level}}), spin_up=False)
            elements = ReservoirModel(PlantParameters(refinement=level)).disc.mesh.mesh.t.shape[1]
            cost = simulate(s, fmus=fmus, record=False).summary["wall_time_steps_s"] / s.n_steps
            rows.append((elements, cost))
        p = np.polyfit(np.log([r[0] for r in rows]), np.log([r[1] for r in rows]), 1)[0]
        costs = ", ".join(f"{e} elements {c * 1e3:.2f} ms" for e, c in rows)
        print(f"3. {'with a second cosim run on the other core' if loaded else 'quiet'}: "
              f"{costs}; growth exponent {p:.2f}")
    finally:
        if load:
            load.kill()
            load.wait()


def scripts(fmus: Path, instructions: bool) -> None:
    runs = [("native_step.py", []),
            ("monolithic_bdf.py", ["--years", "3", "--budget", "300", "--fmus", str(fmus)]),
            ("sweep_speedup.py", ["--fmus", str(fmus)])]
    if instructions:
        runs.append(("instructions.py", ["--fmus", str(fmus.resolve())]))
    for script, args in runs:
        print(f"4. python benchmarks/{script} {' '.join(args)}", flush=True)
        out = subprocess.run([sys.executable, str(HERE / script), *args], capture_output=True,
                             text=True)
        text = out.stdout.strip()
        if out.returncode:  # its error under what it printed: a failure was printed as a
            # half section, with nothing to say the rest was missing
            text += f"\nFAILED (exit {out.returncode}):\n{out.stderr.strip()[-1500:]}"
        print("   " + text.strip().replace("\n", "\n   "))


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--repeat", type=int, default=5)
    a.add_argument("--quick", action="store_true", help="skip the long parts 3 and 4")
    a.add_argument("--fmus", type=Path, default=Path("fmus"))
    a.add_argument("--instructions", action="store_true",
                   help="also count instructions a step under valgrind (instructions.py)")
    a.add_argument("--page", type=Path, help="also write the output as this markdown page")
    args = a.parse_args(argv)
    from cosim.engine.fmus import build_fmus
    build_fmus(args.fmus)
    if args.page:
        with _Tee() as printed:
            _measure(args)
        args.page.write_text(page(printed.getvalue(), argv))
        print(f"wrote {args.page}")
    else:
        _measure(args)


def _measure(args) -> None:
    header()
    whole_run(args.fmus, args.repeat)
    step_costs(args.fmus, args.repeat)
    if not args.quick:
        for loaded in (False, True):
            scaling(args.fmus, (2, 3, 4), loaded)
        scripts(args.fmus, args.instructions)


class _Tee(io.StringIO):
    """What is printed, kept as well as shown (the long parts print as they go)."""

    def __enter__(self):
        self._stdout, sys.stdout = sys.stdout, self
        return self

    def __exit__(self, *exc):
        sys.stdout = self._stdout

    def write(self, text: str) -> int:
        self._stdout.write(text)
        return super().write(text)

    def flush(self) -> None:
        self._stdout.flush()


def page(printed: str, argv) -> str:
    """The markdown page of one run's output: the header lines first, then the output."""
    lines = printed.rstrip().splitlines()
    head = [line[2:] for line in lines if line.startswith("# ")]
    body = [line for line in lines if not line.startswith("# ")]
    command = " ".join(["python benchmarks/all.py", *(argv if argv is not None
                                                       else sys.argv[1:])])
    what = __doc__.split("\n\n", 2)[2].split("\n\n``--page")[0]
    return "\n".join([
        "# Benchmarks", "",
        f"Generated by `{command}`; not edited by hand. Every speed figure the other pages "
        "quote is from here. Run it again after a change to the code, on a quiet machine, "
        "and commit the page with the change. Times are medians of interleaved runs; this "
        "kind of machine (a shared 2-core VM) has been seen to change speed by about 2x "
        "from one process to the next, so compare figures of one run, not across runs.",
        "", *(f"- {line}" for line in head), "",
        "## What is measured", "", what.replace("``", "`"), "",
        "## Output", "", "```text", *body, "```", ""])


if __name__ == "__main__":
    main()
