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

from cosim.checkpoint import CheckpointError
from cosim.folder import resume, run_into
from cosim.observers import Observer

WALL = ("wall_time_loop_s", "wall_time_spin_up_s", "wall_time_steps_s", "wall_time_s")


def _summary(path):
    s = json.loads((path / "summary.json").read_text())
    return {k: v for k, v in s.items() if k not in WALL}


def _cosim(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_checkpoints_do_not_change_the_results(short_scenario, fmu_dir, tmp_path):
    plain = run_into(short_scenario, tmp_path / "plain", fmu_dir).summary
    ck = run_into(short_scenario, tmp_path / "ck", fmu_dir, checkpoint_every=30 * 86400.0).summary
    assert (tmp_path / "plain" / "results.csv").read_bytes() == \
        (tmp_path / "ck" / "results.csv").read_bytes()
    for key, value in plain.items():
        if key not in WALL + ("source",) and isinstance(value, float):
            assert ck[key] == pytest.approx(value, rel=1e-12, abs=1e-300), key
    assert not (tmp_path / "ck" / "checkpoint.bin").exists()  # removed when complete


def test_the_run_record_keeps_the_weights_the_run_used(short_scenario, fmu_dir, tmp_path):
    """run.json holds W itself, not the recipe "optimised": a resume must not depend on a
    local search ending in the same corner in another process."""
    out = tmp_path / "ck"
    summary = run_into(short_scenario, out, fmu_dir, checkpoint_every=30 * 86400.0).summary
    recorded = json.loads((out / "run.json").read_text())["scenario"]
    assert recorded["weights"] == "given"
    assert [list(row) for row in recorded["weight_values"]] == summary["weights"]


@pytest.mark.parametrize("seed", [1, pytest.param(2, marks=pytest.mark.long)])
def test_sigkill_at_a_random_moment_then_resume_is_identical(fmu_dir, tmp_path, seed):
    # --no-cache: a cached spin-up would let the run end before the kill lands
    args = ["run", "scenario-1", "--stop", "12y", "--checkpoint-every", "2y", "--no-plots",
            "--quiet", "--no-cache", "--fmus", str(fmu_dir)]
    reference = _cosim(*args, "--out", str(tmp_path / "ref"))
    assert reference.wait(timeout=600) == 0, reference.stderr.read()
    out = tmp_path / "killed"
    rng = random.Random(seed)
    kills = []
    for attempt in range(2):  # kill the run, then kill its resume as well
        proc = _cosim(*(args if attempt == 0 else ["resume", str(out), "--no-plots", "--quiet"]),
                      *(["--out", str(out)] if attempt == 0 else []))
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
                        "--quiet"], capture_output=True, text=True, timeout=600)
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
    out = tmp_path / "run"
    _interrupted_run(short_scenario, fmu_dir, out)
    run = json.loads((out / "run.json").read_text())
    run["fmu_sha256"][0] = "0" * 64
    (out / "run.json").write_text(json.dumps(run))
    with pytest.raises(CheckpointError, match="FMUs .* changed since the run started"):
        resume(out)


def test_resume_of_nothing_is_one_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "resume", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "run.json: no run to resume here" in r.stderr
    assert r.stderr.count("\n") == 1


def test_a_feedforward_run_resumed_from_its_checkpoint_is_identical(fmu_dir, tmp_path):
    """The controller's state holds the held Q_ff sample; a wrong plant (beta 25 % low)
    makes sigma and nu non-trivial."""
    from tests.master.test_feedforward import short
    s = short("scenario-1-optimal", days=150).with_options(
        overrides={"plant": {"compressibility": 0.75 * 5.7e-10}})
    run_into(s, tmp_path / "ref", fmu_dir)
    out = tmp_path / "resumed"
    _interrupted_run(s, fmu_dir, out)
    resume(out)
    assert (out / "results.csv").read_bytes() == (tmp_path / "ref" / "results.csv").read_bytes()
    # the means after the transient are summed over the observers' blocks, which a resume
    # cuts elsewhere: equal to the last bits, not bitwise
    ref, got = _summary(tmp_path / "ref"), _summary(out)
    for key, value in ref.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-300), key
        elif key != "source":
            assert got[key] == value, key
