"""Partial files in a folder other users can write to: a symlink planted at a partial's
name must never be followed. With fixed names (``summary.json.partial``), a run as root
overwrote the root-owned file such a link pointed to. Each partial is now created new
(O_CREAT | O_EXCL | O_NOFOLLOW) under a name no one can guess, that still holds
``.partial`` (the interrupt handling removes files by it), and renamed atomically."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from cosim import files

PLANTED = ["summary.json.partial", "baseline.csv.partial", "run.json.partial",
           "checkpoint.bin.partial", "outputs.partial.png", "events.partial.png",
           "results.csv.partial"]


@pytest.fixture(scope="module")
def planted_run(tmp_path_factory, fmu_dir, plant_fmu_path, controller_fmu_path):
    """A checkpointed run into a folder where a link to a file of someone else's waits
    at each partial name the run used to write."""
    folder = tmp_path_factory.mktemp("planted")
    (folder / "out").mkdir()
    victims = {}
    for name in PLANTED:
        victims[name] = folder / f"victim-{name}"
        victims[name].write_text("not yours\n")
        os.symlink(victims[name], folder / "out" / name)
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--stop", "30d", "--out",
                        "out", "--no-build", "--fmus", str(fmu_dir), "--quiet",
                        "--checkpoint-every", "10d"],
                       capture_output=True, text=True, cwd=folder, timeout=300)
    return r, folder / "out", victims


def test_a_run_writes_through_no_planted_link(planted_run):
    r, out, victims = planted_run
    assert r.returncode == 0, r.stderr
    for name, victim in victims.items():
        if name != "results.csv.partial":
            assert victim.read_text() == "not yours\n", name
    for name in ("baseline.csv", "summary.json", "outputs.png"):
        assert (out / name).is_file() and not (out / name).is_symlink(), name


def test_the_streamed_results_partial_follows_no_planted_link(planted_run):
    r, out, victims = planted_run
    assert victims["results.csv.partial"].read_text() == "not yours\n"
    assert not (out / "results.csv").is_symlink()


def test_a_link_at_the_name_drawn_is_skipped_not_followed(tmp_path, monkeypatch):
    victim = tmp_path / "victim"
    victim.write_text("not yours")
    tokens = iter(["planted", "own", "own"])
    monkeypatch.setattr(files.secrets, "token_hex", lambda n: next(tokens))
    os.symlink(victim, tmp_path / "summary.json.planted.partial")
    files.atomic_write(tmp_path / "summary.json", "{}\n")
    with files.replacing(tmp_path / "outputs.png", keep_suffix=True) as partial:
        assert partial.name == "outputs.own.partial.png"
        partial.write_bytes(b"png")
    assert victim.read_text() == "not yours"
    assert (tmp_path / "summary.json").read_text() == "{}\n"
    assert (tmp_path / "outputs.png").read_bytes() == b"png"


def test_a_partial_swapped_for_a_link_while_written_is_not_published(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("not yours")
    with pytest.raises(files.PartialFileError, match="replaced by another file"):
        with files.replacing(tmp_path / "metrics.csv") as partial:
            partial.unlink()
            os.symlink(victim, partial)
    assert not (tmp_path / "metrics.csv").exists() and victim.read_text() == "not yours"


def test_a_link_planted_at_the_target_is_replaced_not_written_through(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("not yours")
    os.symlink(victim, tmp_path / "summary.json")
    files.atomic_write(tmp_path / "summary.json", "{}\n")
    assert victim.read_text() == "not yours"
    assert not (tmp_path / "summary.json").is_symlink()


def test_results_partial_opens_refuse_links(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("not yours")
    os.symlink(victim, tmp_path / "results.csv.partial")
    with pytest.raises(OSError):
        files.open_existing(tmp_path / "results.csv.partial")
    with files.open_new(tmp_path / "results.csv.partial") as f:
        f.write(b"time\n")
    assert victim.read_text() == "not yours"
    assert not (tmp_path / "results.csv.partial").is_symlink()


def test_the_sweep_log_appends_through_no_link(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("not yours")
    os.symlink(victim, tmp_path / "samples.jsonl")
    with pytest.raises(OSError):
        files.open_append(tmp_path / "samples.jsonl")
    with files.open_append(tmp_path / "own.jsonl", encoding="utf-8") as f:
        f.write("{}\n")
    assert victim.read_text() == "not yours"


def test_partials_keep_their_marker_and_leave_nothing_on_failure(tmp_path):
    with pytest.raises(RuntimeError):
        with files.replacing(tmp_path / "a.json") as partial:
            assert ".partial" in partial.name and partial.parent == tmp_path
            assert list(tmp_path.glob(files.partial_pattern(tmp_path / "a.json"))) == [partial]
            raise RuntimeError
    assert list(tmp_path.iterdir()) == []
