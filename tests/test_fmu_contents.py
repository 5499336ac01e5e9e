"""What an FMU's build computes once so that no instantiation computes it again: the
controller's default W (a half-second search), and the bytecode of every shipped module
(an FMU is extracted afresh for every run)."""
from __future__ import annotations

import json
import sys
import zipfile
from importlib.util import cache_from_source, source_hash

import fmpy
import numpy as np
import pytest

from controller_fmu.table import default_weights


def test_the_controller_ships_the_default_w_its_build_computed(controller_fmu_path):
    with zipfile.ZipFile(controller_fmu_path) as z:
        name = next(n for n in z.namelist() if n.endswith("controller_fmu/default_weights.json"))
        shipped = json.loads(z.read(name))
    row = np.array(next(iter(shipped.values())))
    assert row.tobytes() == default_weights()[0].tobytes()  # the search's, bit for bit
    md = fmpy.read_model_description(str(controller_fmu_path))
    start = {v.name: float(v.start) for v in md.modelVariables if v.name.startswith("W[1,")}
    assert [start[f"W[1,{j + 1}]"] for j in range(len(row))] == row.tolist()


def test_every_shipped_module_has_its_current_bytecode(plant_fmu_path, controller_fmu_path):
    for fmu in (plant_fmu_path, controller_fmu_path):
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            modules = [n for n in names if n.startswith("resources/_cosim_") and n.endswith(".py")]
            assert modules
            for module in modules:
                pyc = cache_from_source(module)
                assert pyc in names, pyc
                data = z.read(pyc)
                # hash-based and checked (flags 0b11), for this Python, of this source
                assert int.from_bytes(data[4:8], "little") == 0b11
                assert data[8:16] == source_hash(z.read(module)), module
                assert sys.implementation.cache_tag in pyc


@pytest.mark.long  # four builds, 13 s: CI runs it
def test_two_builds_of_the_same_sources_are_the_same_bytes(tmp_path):
    """Reproducible FMUs: entries in name order with one fixed time, bytecode compiled
    with a fixed hash seed. Each build in its own process, with its own string hashes."""
    import os
    import subprocess
    script = ("import sys\nfrom plant_fmu.build import build_plant_fmu\n"
              "from controller_fmu.build import build_controller_fmu\n"
              "build_plant_fmu(sys.argv[1], force=True)\n"
              "build_controller_fmu(sys.argv[1], force=True)\n")
    for seed, folder in (("1", "a"), ("2", "b")):
        subprocess.run([sys.executable, "-c", script, str(tmp_path / folder)], check=True,
                       env=dict(os.environ, PYTHONHASHSEED=seed), capture_output=True)
    for name in ("ReservoirPlant.fmu", "SuperTwistingController.fmu"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
