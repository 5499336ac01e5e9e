"""The library call: ``cosim.simulate()`` returns named columns with units, the baseline
and the summary; observers see exactly the rows it returns; a cache hit changes nothing;
a result saved and loaded back is the same to the bit."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import cosim
from cosim.engine.cache import SpinUpCache
from cosim.results.observers import Observer
from cosim.results.result import Result
from cosim.scenarios.scenario import ScenarioError
from cosim.results.table import rounded

WALL = ("wall_time_loop_s", "wall_time_spin_up_s", "wall_time_steps_s", "wall_time_s")


def _same(a: Result, b: Result) -> None:
    assert a.names == b.names and a.table.units == b.table.units
    assert np.array_equal(a.table.rows, b.table.rows)
    assert np.array_equal(a.baseline.rows, b.baseline.rows)
    assert {k: v for k, v in a.summary.items() if k not in WALL} == \
        {k: v for k, v in b.summary.items() if k not in WALL}


def test_result_holds_named_columns_with_units_and_the_run(short_scenario, fmu_dir):
    r = cosim.simulate(short_scenario, fmus=fmu_dir, record_every=7)
    n = short_scenario.n_steps
    assert np.array_equal(r.time, short_scenario.step * np.array(sorted(set(range(0, n + 1, 7))
                                                                       | {n})))
    assert r.unit("plant.y_u[1]") == "Pa" and r.unit("controller.Q[3]") == "m3/s"
    assert r.unit("time") == "s" and r["plant.y_u[1]"].shape == r.time.shape
    assert r.scenario is short_scenario or r.scenario.name == short_scenario.name
    # the whole-reservoir count is the plant's own integral over the run
    events = r["plant.events"]
    assert r.summary["events"] == pytest.approx(events[-1] - events[0], rel=1e-12)
    assert r.baseline["time"][-1] == pytest.approx(r.time[-1])
    with pytest.raises(KeyError, match="no column 'plant.nothing'"):
        r["plant.nothing"]


def test_observers_see_exactly_the_rows_of_the_result(short_scenario, fmu_dir):
    class Keep(Observer):
        def on_start(self, run):
            self.columns, self.steps, self.blocks = run.recorded_columns, [], []
            self.kept = run.kept

        def on_step(self, k, t, row):
            self.steps.append((k, t, row.copy()))

        def on_block(self, k0, rows):
            self.blocks.append(rows.copy())

        def on_end(self, completed):
            self.completed = completed
    keep = Keep()
    r = cosim.simulate(short_scenario, fmus=fmu_dir, observers=[keep])
    assert keep.completed and keep.columns == r.names
    # observers see every column; the result holds the recorded ones
    assert np.array_equal(keep.kept(np.vstack(keep.blocks)), r.table.rows)
    assert np.array_equal(keep.kept(np.array([s[2] for s in keep.steps])), r.table.rows)
    assert [s[1] for s in keep.steps] == [short_scenario.start + s[0] * short_scenario.step
                                          for s in keep.steps]


def test_a_cache_hit_gives_bitwise_the_fresh_run(short_scenario, fmu_dir, tmp_path):
    cache = SpinUpCache(tmp_path / "cache")
    fresh = cosim.simulate(short_scenario, fmus=fmu_dir)
    first = cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache)
    again = cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache)
    assert (cache.misses, cache.hits) == (1, 1)
    _same(fresh, first)
    _same(fresh, again)
    # another plant is another key
    cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache,
                   set={"plant.diffusivity": 0.9 * 12.222222222222221})
    assert cache.misses == 2
    # the in-process engine caches its model state as well
    pure = [cosim.simulate(short_scenario, engine="inprocess", cache=cache) for _ in range(2)]
    assert cache.hits == 2
    _same(pure[0], pure[1])


def test_a_shorter_run_is_served_by_a_longer_runs_entry(short_scenario, fmu_dir, tmp_path):
    """--stop changes the number of steps, not the spin-up: the baseline of the shorter
    run is the first rows of the longer one's, bit for bit; a longer run is a miss."""
    cache = SpinUpCache(tmp_path / "cache")
    cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache)
    shorter = short_scenario.with_options(duration=100 * 86400.0)
    _same(cosim.simulate(shorter, fmus=fmu_dir), cosim.simulate(shorter, fmus=fmu_dir,
                                                                 cache=cache))
    assert (cache.misses, cache.hits) == (1, 1)
    cosim.simulate(short_scenario.with_options(duration=400 * 86400.0), fmus=fmu_dir,
                   cache=cache)
    assert cache.misses == 2


def test_a_corrupted_cache_entry_is_a_miss(short_scenario, fmu_dir, tmp_path):
    cache = SpinUpCache(tmp_path / "cache")
    fresh = cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache)
    (entry,) = (tmp_path / "cache").iterdir()
    entry.write_bytes(entry.read_bytes()[:-10])
    _same(fresh, cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache))
    assert cache.hits == 0 and cache.misses == 2


def test_a_cache_that_cannot_be_written_keeps_nothing_and_fails_nothing(
        short_scenario, fmu_dir, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    cache = SpinUpCache(blocker / "cache")  # mkdir under a file: NotADirectoryError
    fresh = cosim.simulate(short_scenario, fmus=fmu_dir)
    _same(fresh, cosim.simulate(short_scenario, fmus=fmu_dir, cache=cache))
    assert cache.misses == 1 and cache.failure.startswith(str(blocker / "cache"))
    cache.save_weights()  # the W searches too
    assert not (blocker / "cache").exists()


def test_saved_result_loads_back_bitwise(short_scenario, fmu_dir, tmp_path):
    r = cosim.simulate(short_scenario, fmus=fmu_dir)
    back = Result.load(r.save(tmp_path / "out"))
    assert back.names == r.names
    # results.csv holds 12 significant digits, the baseline every digit
    assert np.array_equal(back.table.rows, rounded(r.table.rows))
    np.testing.assert_allclose(back.table.rows, r.table.rows, rtol=5.001e-12, atol=0)
    assert np.array_equal(back.baseline.rows, r.baseline.rows)
    assert back.summary == r.summary
    paths = back.plot(tmp_path / "out")
    assert [p.name for p in paths] == ["outputs.png", "wells.png", "error_norm.png",
                                       "events.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    assert not list((tmp_path / "out").glob("*.partial*"))


def test_set_overrides_reach_the_plant_and_errors_name_them(short_scenario, fmu_dir):
    r = cosim.simulate(short_scenario, engine="inprocess", stop="60d",
                       set={"plant.compressibility": 1.2 * 5.7e-10})
    assert r.scenario.plant["compressibility"] == 1.2 * 5.7e-10
    assert r.summary["steps"] == 60
    with pytest.raises(ScenarioError, match=r"set= plant.diffusivity=-1: diffusivity must be"):
        cosim.simulate(short_scenario, engine="inprocess", set={"plant.diffusivity": -1})
    with pytest.raises(ScenarioError, match="expected 'plant.NAME' or 'controller.NAME'"):
        cosim.simulate(short_scenario, set={"diffusivity": 1.0})
    with pytest.raises(ValueError, match="engine must be one of fmu, inprocess"):
        cosim.simulate(short_scenario, engine="matlab")


@pytest.mark.long  # over 4 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_the_readme_example_runs_in_a_fresh_interpreter(tmp_path):
    """The README's first Python lines, on a shortened run (the FMUs are built into the
    library's default folder, here the tests' private cache)."""
    code = ("import cosim; r = cosim.simulate('scenario-1', stop='30d'); "
            "print(r.summary['events'], r['plant.y_u[1]'].size)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    events, n = out.stdout.split()
    assert float(events) > 0 and int(n) == 31
    assert list(tmp_path.iterdir()) == []  # the library wrote nothing where it ran


def test_two_runs_writing_one_cache_entry_at_once_both_succeed(tmp_path):
    """The user cache is shared by runs side by side: two processes writing the same entry
    at the same moment must not share a partial file (each write succeeds, the entry is
    whole)."""
    path = tmp_path / "entry"
    write = ("import sys; from cosim.files import atomic_write\n"
             "for _ in range(300): atomic_write(sys.argv[1], sys.argv[2] * 4096, shared=True)")
    runs = [subprocess.Popen([sys.executable, "-c", write, str(path), letter],
                             stderr=subprocess.PIPE, text=True) for letter in "ab"]
    errors = [(p.wait(timeout=120), p.stderr.read()) for p in runs]
    assert errors == [(0, ""), (0, "")]
    assert path.read_text() in ("a" * 4096, "b" * 4096)
    assert [f.name for f in tmp_path.iterdir()] == ["entry"]
