"""Checkpoints: a run killed with SIGKILL at a random moment and resumed gives the same
files as a run that was never interrupted; nothing half-written is ever called results."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from cosim.engine.checkpoint import CheckpointError
from cosim.results.event_map import EventMap
from cosim.engine.folder import RESUME_KEYS, resume, run_into
from cosim.results.observers import Observer

WALL = ("wall_time_loop_s", "wall_time_spin_up_s", "wall_time_steps_s", "wall_time_s")


def _summary(path):
    """summary.json but what may differ between runs of one scenario: the wall times and
    the resume's provenance."""
    s = json.loads((path / "summary.json").read_text())
    # the built-in files by name: a process started outside the checkout (the resumes
    # below, in CI's non-editable install) finds them in site-packages, the tests' own
    # process in the checkout
    for k in ("source", "geometry"):
        if isinstance(s.get(k), str):
            s[k] = os.path.basename(s[k])
    return {k: v for k, v in s.items() if k not in WALL + RESUME_KEYS}


def _cosim(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def cli_env(tmp_path, fmu_dir):
    """(cwd, env) for a cosim process whose own FMU folder, by default, is ``fmu_dir``:
    ``fmus/`` in its working folder and the per-user one both name it."""
    cwd, cache = tmp_path / "cwd", tmp_path / "xdg"
    (cache / "induced-seismicity-cosim").mkdir(parents=True, exist_ok=True)
    cwd.mkdir(exist_ok=True)
    for link in (cwd / "fmus", cache / "induced-seismicity-cosim" / "fmus"):
        if not link.exists():
            link.symlink_to(fmu_dir, target_is_directory=True)
    return cwd, {**os.environ, "XDG_CACHE_HOME": str(cache)}


def test_checkpoints_and_a_resume_do_not_change_the_results(short_scenario, fmu_dir,
                                                             tmp_path):
    """Bit for bit, summary.json included: the checkpoints flush the metrics' blocks
    early and a resume starts them at its k, which changed the sums' last digits."""
    run_into(short_scenario, tmp_path / "plain", fmu_dir)
    run_into(short_scenario, tmp_path / "ck", fmu_dir, checkpoint_every=30 * 86400.0)
    _interrupted_run(short_scenario, fmu_dir, tmp_path / "resumed")
    resumed = resume(tmp_path / "resumed", fmus=fmu_dir).summary
    for out in ("ck", "resumed"):
        assert (tmp_path / "plain" / "results.csv").read_bytes() == \
            (tmp_path / out / "results.csv").read_bytes()
        assert _summary(tmp_path / out) == _summary(tmp_path / "plain"), out
        assert EventMap.load(tmp_path / out).node_events.tobytes() == \
            EventMap.load(tmp_path / "plain").node_events.tobytes(), out
        assert not (tmp_path / out / "checkpoint.bin").exists()  # removed when complete
    assert resumed["resumed_at_step"] == 60


def test_the_run_record_keeps_the_weights_the_run_used(short_scenario, fmu_dir, tmp_path):
    """run.json holds W itself, not the recipe "optimised": a resume must not depend on a
    local search ending in the same corner in another process."""
    out = tmp_path / "ck"
    summary = run_into(short_scenario, out, fmu_dir, checkpoint_every=30 * 86400.0).summary
    recorded = json.loads((out / "run.json").read_text())["scenario"]
    assert recorded["weights"] == "given"
    assert [list(row) for row in recorded["weight_values"]] == summary["weights"]


@pytest.mark.long  # 19 s a seed; test_checkpoints_and_a_resume_do_not_change_the_results is quick
@pytest.mark.parametrize("seed", [1, 2])
def test_sigkill_at_a_random_moment_then_resume_is_identical(fmu_dir, tmp_path, seed):
    # --no-cache: a cached spin-up would let the run end before the kill lands
    args = ["run", "scenario-1", "--stop", "12y", "--checkpoint-every", "2y", "--no-plots",
            "--quiet", "--no-cache", "--fmus", str(fmu_dir)]
    cwd, env = cli_env(tmp_path, fmu_dir)  # a resume's own FMUs: fmu_dir
    reference = _cosim(*args, "--out", str(tmp_path / "ref"))
    assert reference.wait(timeout=600) == 0, reference.stderr.read()
    out = tmp_path / "killed"
    rng = random.Random(seed)
    kills = []
    for attempt in range(2):  # kill the run, then kill its resume as well
        proc = _cosim(*(args if attempt == 0 else ["resume", str(out), "--no-plots", "--quiet"]),
                      *(["--out", str(out)] if attempt == 0 else []), cwd=cwd, env=env)
        deadline = time.monotonic() + 60
        while not (out / "run.json").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        delay = rng.uniform(0.2, 2.5)
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        # the run had ended if results.csv is there (the kill may land while the process
        # shuts down), and then its summary is written too: results.csv comes last
        ended = (out / "results.csv").exists()
        kills.append((delay, proc.returncode, ended))
        assert ended or proc.returncode != 0
        if ended:  # nothing left to resume
            assert (out / "summary.json").exists() and (out / "baseline.csv").exists()
            break
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "resume", str(out), "--no-plots",
                        "--quiet"], capture_output=True, text=True, timeout=600, cwd=cwd, env=env)
    if "already complete" in r.stderr:  # the last kill came after the end
        assert kills[-1][2]
    else:
        assert r.returncode == 0, (kills, r.stderr)
    assert (out / "results.csv").read_bytes() == (tmp_path / "ref" / "results.csv").read_bytes(), kills
    assert _summary(out) == _summary(tmp_path / "ref"), kills
    assert not (out / "results.csv.partial").exists()


def _interrupted_run(short_scenario, fmu_dir, out):
    """A checkpointed run stopped after its first checkpoint, as a kill would leave it."""
    class Stop(Observer):
        def on_block(self, k0, rows):
            if (out / "checkpoint.bin").exists():
                raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_into(short_scenario, out, fmu_dir, checkpoint_every=60 * 86400.0,
                 observers=[Stop()])
    assert (out / "results.csv.partial").exists() and not (out / "results.csv").exists()


def test_corrupted_checkpoint_is_refused_naming_the_file(short_scenario, fmu_dir, tmp_path):
    out = tmp_path / "run"
    _interrupted_run(short_scenario, fmu_dir, out)
    blob = bytearray((out / "checkpoint.bin").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (out / "checkpoint.bin").write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="checkpoint.bin: not a usable checkpoint"):
        resume(out)


def test_resume_refuses_fmus_that_changed(short_scenario, fmu_dir, tmp_path):
    """FMUs that are not of the run's identity (here: their fingerprint says other
    sources) in the folder a resume is given, which it may not rebuild."""
    import shutil
    import zipfile
    out = tmp_path / "run"
    _interrupted_run(short_scenario, fmu_dir, out)
    other = tmp_path / "other-fmus"
    other.mkdir()
    shutil.copy(fmu_dir / "SuperTwistingController.fmu", other)
    with zipfile.ZipFile(fmu_dir / "ReservoirPlant.fmu") as src, \
            zipfile.ZipFile(other / "ReservoirPlant.fmu", "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            dst.writestr(item, b"0" * 64 + b"\n" if item.filename.endswith("fingerprint.txt")
                         else data)
    with pytest.raises(CheckpointError, match="FMUs .* changed since the run started"):
        resume(out, fmus=other, build=False)


def test_resume_of_nothing_is_one_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "resume", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "run.json: no run to resume here" in r.stderr
    assert r.stderr.count("\n") == 1


@pytest.mark.long  # 10 s on 2 cores: CI runs it, -m 'not long' skips it
def test_a_feedforward_run_resumed_from_its_checkpoint_is_identical(fmu_dir, tmp_path):
    """The controller's state holds the held Q_ff sample; a wrong plant (beta 25 % low)
    makes sigma and nu non-trivial."""
    from tests.master.test_feedforward import short
    s = short("scenario-1-optimal", days=150).with_options(
        overrides={"plant": {"compressibility": 0.75 * 5.7e-10}})
    run_into(s, tmp_path / "ref", fmu_dir)
    out = tmp_path / "resumed"
    _interrupted_run(s, fmu_dir, out)
    resume(out, fmus=fmu_dir)
    assert (out / "results.csv").read_bytes() == (tmp_path / "ref" / "results.csv").read_bytes()
    assert _summary(out) == _summary(tmp_path / "ref")
