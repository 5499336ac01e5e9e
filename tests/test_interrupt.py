"""Ctrl-C (and SIGTERM) at any moment of ``cosim run``: spin-up, the loop, writing,
plotting. Each run gets the signal at a seeded moment after its handler is installed
(``cosim.cli.main`` installs it first; the test waits until /proc says SIGTERM is caught,
since before that the interpreter is still starting and the signal is Python's own). It
must end with exit 130 (143 for SIGTERM) and one line saying so, no traceback or crash
message, and leave no partial file and no half-written file, in the output folder or the
spin-up cache.
"""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

SEED = 13


def _cosim() -> list[str]:
    exe = Path(sys.executable).with_name("cosim")
    return [str(exe)] if exe.is_file() else [shutil.which("cosim") or "cosim"]


def _handler_installed(pid: int) -> bool:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        return False
    return False


def _interrupt(command: list[str], delay: float, signum: int, env) -> tuple[int, str, bool]:
    """(exit code, stderr, whether the signal was sent before the run ended)."""
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env)
    deadline = time.monotonic() + 60
    while not _handler_installed(proc.pid) and proc.poll() is None:
        assert time.monotonic() < deadline, "cosim never installed its handler"
        time.sleep(0.002)
    while delay > 0 and proc.poll() is None:
        step = min(delay, 0.01)
        time.sleep(step)
        delay -= step
    sent = proc.poll() is None
    if sent:
        proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err, sent


def _complete(path: Path) -> bool:
    data = path.read_bytes()
    if path.suffix == ".png":
        return data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")
    if path.suffix == ".json":
        json.loads(data)
        return True
    if path.suffix == ".csv":
        return data.endswith(b"\n") and len(data.splitlines()) > 2
    return True


@pytest.mark.parametrize("runs, terms", [
    # 16 SIGINTs and 4 SIGTERMs at random moments of a whole run: 30 + 4 took 47 s of a
    # full suite over 11 minutes, and the suite is to stay near 10
    pytest.param(16, 4, marks=pytest.mark.long, id="20-moments"),
])
def test_sigint_at_any_moment_exits_130_and_leaves_no_partial_file(
        runs, terms, fmu_dir, plant_fmu_path, controller_fmu_path, tmp_path):
    env = dict(os.environ)

    def command(k):
        return [*_cosim(), "run", "--stop", "2y", "--fmus", str(fmu_dir), "--out",
                str(tmp_path / f"run{k}"), "--no-build"] + (["--no-cache"] if k % 2 else [])

    # the moments are drawn over the length of a whole run (about 3 s here: spin-up, two
    # years, writing, four plots), timed from its handler's installation
    start = time.monotonic()
    code, err, _ = _interrupt(command(1), 1e9, signal.SIGINT, env)
    assert code == 0, err[-3000:]
    length = time.monotonic() - start
    rng = random.Random(SEED + runs)
    cases = [(k, rng.uniform(0.0, length), signal.SIGINT if k < runs else signal.SIGTERM)
             for k in range(runs + terms)]

    def one(case):
        k, delay, signum = case
        return case, tmp_path / f"run{k}", _interrupt(command(k), delay, signum, env)

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(one, cases))
    interrupted = 0
    for (k, delay, signum), out, (code, err, sent) in results:
        where = f"run {k}, {signal.Signals(signum).name} after {delay:.3f} s"
        assert "Traceback" not in err and "Fatal" not in err and "Segmentation" not in err, \
            (where, err[-3000:])
        if code == 0:  # the run had finished when the signal came
            assert "interrupted" not in err, (where, err)
        else:
            assert sent and code == {signal.SIGINT: 130, signal.SIGTERM: 143}[signum], \
                (where, code, err[-3000:])
            lines = [line for line in err.splitlines() if "interrupted" in line]
            assert lines == [f"cosim: interrupted ({signal.Signals(signum).name})"], \
                (where, err[-3000:])
            interrupted += 1
        files = list(out.rglob("*")) if out.exists() else []
        assert not [f for f in files if ".partial" in f.name], (where, files)
        for f in files:
            assert f.is_dir() or _complete(f), (where, f)
    cache = Path(os.environ["XDG_CACHE_HOME"])
    assert not [f for f in cache.rglob("*") if ".partial" in f.name]
    assert interrupted >= len(cases) // 2, interrupted  # most runs were cut, not finished


def _compiler_running(pgid: int) -> bool:
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        comm, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:]
        if int(rest.split()[2]) == pgid and comm in ("cc", "gcc", "cc1", "as", "ld", "collect2"):
            return True
    return False


@pytest.mark.long  # an FMU build: ~5 s, in CI
def test_ctrl_c_while_the_fmu_layer_compiles_leaves_no_fmu(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, the C compiler included. The
    build must stop with exit 130 and write nothing: it used to wait out the build (its
    frames counted as inside an FMI call), see the killed compiler as "no compiler" and
    write an FMU without its FMI layer, which later runs then took as up to date."""
    out = tmp_path / "fmus"
    proc = subprocess.Popen(_cosim() + ["build", "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while not _compiler_running(proc.pid):
        assert proc.poll() is None and time.monotonic() < deadline, "the compiler never ran"
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "cosim: interrupted (SIGINT)"
    assert "Traceback" not in err and "without its FMI layer" not in err
    assert not list(out.glob("*.fmu")) and not [f for f in out.iterdir() if "partial" in f.name]


_SLOW_SEARCH = '''
import os, pathlib
import controller_fmu.weights as weights
_original = weights._optimise


def _endless(B0, pattern, starts, seed):
    pathlib.Path(os.environ["COSIM_TEST_SEARCHING"]).touch()
    return _original(B0, pattern, 10**6, seed)  # minutes of SLSQP in controller_fmu frames


weights._optimise = _endless
'''


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_w_search_ends_the_run_at_once(tmp_path, signum):
    """The W search runs in the master, in controller_fmu's code but in no FMI call. The
    guard took every controller_fmu frame for one and waited the search out (up to 9.5 s
    seen); here the search would take minutes."""
    (tmp_path / "sitecustomize.py").write_text(_SLOW_SEARCH)
    marker = tmp_path / "searching"
    env = dict(os.environ, COSIM_TEST_SEARCHING=str(marker),
               PYTHONPATH=os.pathsep.join([str(tmp_path)] + sys.path))
    proc = subprocess.Popen(_cosim() + ["run", "--stop", "30d", "--no-cache", "--no-build",
                                        "--fmus", str(tmp_path / "none"), "--out",
                                        str(tmp_path / "out")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env)
    _wait_for(marker, proc)  # then well inside SLSQP
    _ends_at_once(proc, signum, "the run waited for the W search to end")


def _wait_for(marker: Path, proc) -> None:
    """Until the command has touched ``marker``, and 0.3 s more."""
    deadline = time.monotonic() + 60
    while not marker.exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.01)
    time.sleep(0.3)


def _ends_at_once(proc, signum, waited: str) -> None:
    """``signum`` ends the command within 5 s, with its exit code and one line."""
    sent = time.monotonic()
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(waited)
    assert time.monotonic() - sent < 5, time.monotonic() - sent
    assert proc.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[signum], err
    assert err.strip().splitlines() == [f"cosim: interrupted ({signal.Signals(signum).name})"]


def test_a_signal_inside_an_fmi_call_still_waits_for_the_call_to_return(plant_fmu_path):
    """What the guard must keep deferring: the FMU's Python code under fmi2DoStep."""
    from cosim.engine.fmu_instance import FmuInstance
    from cosim.interrupt import Interrupted, install
    inside = []

    def profile(frame, event, arg):  # sends the signal from the plant's own code
        if event == "call" and frame.f_code.co_name == "advance" and not inside:
            inside.append(frame)
            os.kill(os.getpid(), signal.SIGINT)
    with FmuInstance(plant_fmu_path, "plant") as fmu:
        fmu.setup(0.0)
        fmu.enter_initialization()
        fmu.exit_initialization()
        with pytest.raises(Interrupted), install():
            sys.setprofile(profile)
            try:
                fmu.step(0.0, 86400.0)
                returned = True
            finally:
                sys.setprofile(None)
            while True:  # delivered by the 20 ms recheck, once out of the FMI call
                time.sleep(0.005)
        assert inside and returned
        fmu.step(86400.0, 86400.0)  # the instance took no exception: it still steps


_LONG_NATIVE_LEVEL = '''
import hashlib, os, pathlib
import cosim.studies.convergence as convergence


def _one_long_native_call(scenario, level):
    pathlib.Path(os.environ["COSIM_TEST_LEVEL"]).touch()
    # one C call of minutes that checks no signal, as a fine level's factorisation is
    hashlib.pbkdf2_hmac("sha256", b"x", b"y", 10**9)
    raise AssertionError("not interrupted")


convergence.run_level = _one_long_native_call
'''


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_long_native_call_ends_convergence_at_once(tmp_path, signum):
    """A mesh level runs in a child that the signal ends: in the process, a level-5
    factorisation held SIGINT and SIGTERM for over 60 s. Timed: responsiveness, not
    speed."""
    (tmp_path / "sitecustomize.py").write_text(_LONG_NATIVE_LEVEL)
    marker = tmp_path / "level"
    env = dict(os.environ, COSIM_TEST_LEVEL=str(marker),
               PYTHONPATH=os.pathsep.join([str(tmp_path)] + sys.path))
    proc = subprocess.Popen(_cosim() + ["convergence", "--levels", "0-1", "--stop", "30d"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env)
    _wait_for(marker, proc)  # then inside the call
    children = [int(p) for p in Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
                .read_text().split()]
    _ends_at_once(proc, signum, "the command waited for the native call to end")
    assert children and not any(Path(f"/proc/{pid}").exists() for pid in children)


def test_a_signal_an_extension_turns_into_another_error_is_still_the_signal(monkeypatch,
                                                                            capsys):
    """Seen in CI: SIGINT 1.2 s into a run, during the imports, which include pybind11
    extensions (scipy.spatial's, matplotlib's) whose init turns any exception into
    ImportError("initialization failed"); the command said "cosim: error: initialization
    failed" and exited 1."""
    import importlib

    from cosim import cli
    list_command = importlib.import_module("cosim.cli.list")  # `cosim list`'s module

    def importing_an_extension(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the handler raises Interrupted here
        except BaseException:
            raise ImportError("initialization failed") from None
        raise AssertionError("no signal came")
    monkeypatch.setattr(list_command, "cmd_list", importing_an_extension)
    previous = signal.getsignal(signal.SIGINT)
    try:
        assert cli.main(["list"]) == 130
    finally:  # main leaves SIGINT ignored after an interruption: this process goes on
        signal.signal(signal.SIGINT, previous)
    assert capsys.readouterr().err == "cosim: interrupted (SIGINT)\n"
