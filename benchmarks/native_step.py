"""The steps in C (fmi_facade/native/kernels.h) against the numpy arithmetic and against
the commit before them, every ratio from this one run on this machine.

    python benchmarks/native_step.py [--against d9bf6f9] [--repeat 5] [--rounds 2000]

1. The kernels alone, per step, thread CPU time, medians of interleaved rounds: the
   level-0 plant step (numpy :meth:`ReservoirModel.step` against the kernel called
   through ctypes) and the law without and with the rate limit active on every step
   (:meth:`SampledSuperTwisting.step` against the kernel). ctypes adds ~1 us a call,
   which the FMU's layer does not pay: these ratios are upper bounds.
2. Scenario 1's closed loop (31 years, level 0, H = 1 d, 11323 steps), the steps only:
   through both FMUs with this tree and with ``--against`` (checked out in its own git
   worktree and installed in its own virtual environment, FMUs built by each), and the
   in-process numpy loop of this tree; interleaved, medians, us a step.
3. The same loop in a C host (benchmarks/c_host_loop.c, as a co-simulation tool runs
   it) with this tree's FMUs and with the other commit's, side by side; the difference
   between part 2's loop and this one is what the Python master itself costs a step
   (fmpy's ctypes calls, our master, the recorder and the metrics).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DAY = 86400.0

LOOP = """
import json, sys
try:  # cosim/ as sub-packages (dc55d1c on)
    from cosim.engine.simulation import simulate
    from cosim.scenarios.reader import load_scenario
except ImportError:  # a commit before it
    from cosim.scenario import load_scenario
    from cosim.simulation import simulate
s = load_scenario("scenario-1")
r = simulate(s, engine=sys.argv[1], fmus=sys.argv[2], record=False)
print(json.dumps({"steps_s": r.summary["wall_time_steps_s"], "n": s.n_steps,
                  "events": r.summary["events"]}))
"""


def per_call(function, rounds: int) -> float:
    """Thread CPU seconds a call, over ``rounds`` calls."""
    t = time.thread_time()
    for _ in range(rounds):
        function()
    return (time.thread_time() - t) / rounds


def interleaved(functions: dict, rounds: int, repeat: int) -> dict[str, float]:
    samples = {name: [] for name in functions}
    for _ in range(repeat):
        for name, f in functions.items():
            samples[name].append(per_call(f, rounds))
    return {name: statistics.median(v) for name, v in samples.items()}


def kernels_alone(rounds: int, repeat: int) -> None:
    from controller_fmu.configure import build_law, default_parameters
    from controller_fmu.kernel import ControllerKernel
    from controller_fmu.law import SampledSuperTwisting
    from fmi_facade.native import kernel_steps
    from plant_fmu.kernel import PlantKernel
    from plant_fmu.model import ReservoirModel

    with tempfile.TemporaryDirectory() as tmp:
        step = kernel_steps(Path(tmp))
    model = ReservoirModel()
    kernel = PlantKernel.standalone(model, step["plant"])
    Q = np.random.default_rng(0).normal(0, 5, model.n_wells)
    kernel.values[:model.n_wells] = Q
    plant = interleaved({"numpy": lambda: model.step(Q, DAY),
                         "kernel": lambda: kernel.step(DAY)}, rounds, repeat)
    print(f"1. kernels alone (thread CPU, median of {repeat} rounds of {rounds})")
    print(f"   plant step, level 0:        numpy {plant['numpy'] * 1e6:6.2f} us   kernel "
          f"{plant['kernel'] * 1e6:6.2f} us   ratio {plant['kernel'] / plant['numpy']:.3f}")
    p = default_parameters()
    rng = np.random.default_rng(1)
    for label, q_max in (("law, no rate limit:", None), ("law, rate limit every step:", 0.05)):
        if q_max is not None:
            p.update({"rate_limit": 1.0, "Q_max": q_max})
        law = build_law(p)
        ctrl = SampledSuperTwisting(law)
        k, at = ControllerKernel.standalone(law, step["controller"], p["gamma10"], p["R0star"])
        sigma = rng.normal(0, 1e5, law.m)
        sigma[-1] = 0.3
        D = np.full(law.n_r, -3.0)
        ctrl.start(sigma, D)
        k.load(ctrl)
        k.values[at["y"]], k.values[at["r"]] = sigma * [1, 1, 1, 1, 1, p["gamma10"] * p["R0star"]], 0
        k.values[at["D"]] = D
        times = interleaved({"numpy": lambda: ctrl.step(DAY, sigma, D),
                             "kernel": lambda: k.step(DAY)}, rounds, repeat)
        if q_max is not None:
            assert ctrl.limited and k.flags[1], "the rate limit must be active"
        print(f"   {label:28s} numpy {times['numpy'] * 1e6:6.2f} us   kernel "
              f"{times['kernel'] * 1e6:6.2f} us   ratio {times['kernel'] / times['numpy']:.3f}")


def other_tree(commit: str, tmp: Path) -> tuple[Path, Path]:
    """(its python, its FMU folder): ``commit`` in a worktree, installed in a venv."""
    tree, venv = tmp / "tree", tmp / "venv"
    subprocess.run(["git", "worktree", "add", "--detach", "-f", str(tree), commit], check=True,
                   capture_output=True, cwd=ROOT)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", str(tree)], check=True,
                   capture_output=True)
    return python, tmp / "fmus-other"


def loop_run(python: Path, engine: str, fmus: Path, env: dict) -> float:
    out = subprocess.run([str(python), "-c", LOOP, engine, str(fmus)], capture_output=True,
                         text=True, env=env, cwd=tempfile.gettempdir())
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    r = json.loads(out.stdout.strip().splitlines()[-1])
    return r["steps_s"] / r["n"]


def unpacked(fmu: Path, into: Path) -> tuple[str, str]:
    import fmpy
    into.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(into)
    return str(into), fmpy.read_model_description(str(fmu)).guid


def c_host_arguments(plant: Path, controller: Path, tmp: Path, steps: int) -> list[str]:
    import fmpy
    vr = {}
    for path, who in ((plant, "plant"), (controller, "controller")):
        for v in fmpy.read_model_description(str(path)).modelVariables:
            vr[who, v.name] = v.valueReference

    def first(who, names):
        refs = [vr[who, n] for n in names]
        assert refs == list(range(refs[0], refs[0] + len(refs))), (who, names)
        return str(refs[0])

    wells = [f"Q[{j + 1}]" for j in range(29)]
    y = [f"y_u[{i + 1}]" for i in range(5)] + ["y_R[1]"]
    r = [f"r_u[{i + 1}]" for i in range(5)] + ["r_R[1]"]
    (p_dir, p_guid), (c_dir, c_guid) = unpacked(plant, tmp / "p"), unpacked(controller, tmp / "c")
    return [str(steps), str(DAY), p_dir, p_guid, c_dir, c_guid, first("plant", wells),
            first("plant", y), first("controller", y), first("controller", r),
            first("controller", ["D[1]"]), first("controller", wells)]


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--against", default="d9bf6f9", help="the commit before (default d9bf6f9)")
    a.add_argument("--repeat", type=int, default=5)
    a.add_argument("--rounds", type=int, default=2000)
    a.add_argument("--c-steps", type=int, default=3000)
    args = a.parse_args(argv)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, cwd=ROOT).stdout.strip()
    print(f"# benchmarks/native_step.py, {time.strftime('%Y-%m-%d %H:%M')}, this tree {head}, "
          f"against {args.against}, load average {os.getloadavg()[0]:.2f}")
    kernels_alone(args.rounds, args.repeat)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, XDG_CACHE_HOME=str(tmp / "cache"))
        env.pop("PYTHONPATH", None)
        try:
            python, fmus_other = other_tree(args.against, tmp)
            this = (Path(sys.executable), tmp / "fmus-this")
            for py, fmus in (this, (python, fmus_other)):
                subprocess.run([str(py), "-m", "cosim.cli", "build", "--out", str(fmus)],
                               check=True, capture_output=True, env=env, cwd=tmp)
                loop_run(py, "fmu", fmus, env)  # the spin-up cache, warm
            runs = {"this fmu": [], "other fmu": [], "this inprocess": [],
                    "other inprocess": []}
            for _ in range(args.repeat):
                runs["this fmu"].append(loop_run(this[0], "fmu", this[1], env))
                runs["other fmu"].append(loop_run(python, "fmu", fmus_other, env))
                runs["this inprocess"].append(loop_run(this[0], "inprocess", this[1], env))
                runs["other inprocess"].append(loop_run(python, "inprocess", fmus_other, env))
            us = {k: 1e6 * statistics.median(v) for k, v in runs.items()}
            print(f"2. scenario-1 closed loop, 11323 steps of 1 d, the steps only "
                  f"(wall, median of {args.repeat}, load average {os.getloadavg()[0]:.2f})")
            print(f"   through the FMUs, {args.against}: {us['other fmu']:7.1f} us/step")
            print(f"   through the FMUs, this tree: {us['this fmu']:7.1f} us/step   ratio "
                  f"{us['this fmu'] / us['other fmu']:.3f}")
            print(f"   in-process numpy loop, this tree: {us['this inprocess']:7.1f} us/step   "
                  f"FMUs / in-process {us['this fmu'] / us['this inprocess']:.3f}")
            print(f"   in-process numpy loop, {args.against}: {us['other inprocess']:7.1f} "
                  f"us/step   this / {args.against} "
                  f"{us['this inprocess'] / us['other inprocess']:.3f} (CSR output rows)")

            host = tmp / "c_host_loop"
            subprocess.run(["cc", "-O2", "-o", str(host), str(HERE / "c_host_loop.c"), "-ldl"],
                           check=True)
            hosts = {name: [str(host), *c_host_arguments(fmus / "ReservoirPlant.fmu",
                                                         fmus / "SuperTwistingController.fmu",
                                                         tmp / f"host-{name}", args.c_steps)]
                     for name, fmus in (("this", this[1]), ("other", fmus_other))}
            timed = {name: [] for name in hosts}
            for _ in range(args.repeat):
                for name, cmd in hosts.items():
                    out = subprocess.run(cmd, capture_output=True, text=True, env={}, check=True)
                    timed[name].append([float(x) for x in out.stdout.split()])
            wall = {n: statistics.median(t[0] for t in v) for n, v in timed.items()}
            cpu = {n: statistics.median(t[1] for t in v) for n, v in timed.items()}
            y_R = {n: v[-1][2] for n, v in timed.items()}
            print(f"3. the same law in a C host, {args.c_steps} steps of 1 d "
                  f"(median of {args.repeat})")
            print(f"   {args.against}: {wall['other']:7.1f} us/step wall, {cpu['other']:7.1f} "
                  f"us/step CPU")
            print(f"   this tree: {wall['this']:7.1f} us/step wall, {cpu['this']:7.1f} us/step "
                  f"CPU   ratio {cpu['this'] / cpu['other']:.3f}")
            print(f"   the Python master's share of a step (the loop through the FMUs above, "
                  f"less this C host's): {us['this fmu'] - wall['this']:.1f} us "
                  f"(issue 25 measured 21 us with an empty doStep)")
            print(f"   y_R at the end: {y_R['this']:.15g} (this), {y_R['other']:.15g} "
                  f"(other), relative difference "
                  f"{abs(y_R['this'] - y_R['other']) / abs(y_R['other']):.1e}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "tree")],
                           capture_output=True, cwd=ROOT)


if __name__ == "__main__":
    main()
