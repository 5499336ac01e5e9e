"""Host exit touches no freed memory, in a C host and in fmpy.

pythonfmu 0.7's library destructor releases its interpreter guard after the C++ static
destructors have freed it, a write into freed memory at every exit that the normal
allocator turns into a rare abort ("corrupted double-linked list"; once in a CI run of
test_instances.py's 100 instances, twice in about 20 runs of test_c_host.py's exit test
under load). Under freed_reads_one.c every such use crashes at once, so these tests fail
on every run without the layer's exit handler (fmi_facade/native/cosim_fmi2.c) and pass
with it."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.hosts.test_c_host import HOST, _compile, _run_host, _two_fmu_host_args

SHIM = Path(__file__).with_name("freed_reads_one.c")


@pytest.fixture(scope="module")
def freed_reads_one(tmp_path_factory):
    """The environment that preloads the shim."""
    return {"LD_PRELOAD": str(_compile(SHIM, tmp_path_factory, shared=True))}


def test_the_shim_leaves_an_ordinary_python_process_alone(freed_reads_one):
    """What the FMU's code loads frees no C++ block twice by itself."""
    code = "import numpy, scipy.optimize, scipy.sparse.linalg, skfem, fmpy; print('ok')"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=freed_reads_one, timeout=300)
    assert (r.returncode, r.stdout.strip()) == (0, "ok"), r.stderr[-2000:]


@pytest.mark.parametrize("name", ["plant", "controller"])
def test_c_host_exit_uses_no_freed_memory(name, plant_fmu_path, controller_fmu_path,
                                          tmp_path, tmp_path_factory, freed_reads_one):
    host = _compile(HOST, tmp_path_factory)
    path = plant_fmu_path if name == "plant" else controller_fmu_path
    r, _ = _run_host(host, path, tmp_path, name, env=freed_reads_one)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])


def test_two_fmus_in_one_c_host_exit_using_no_freed_memory(plant_fmu_path, controller_fmu_path,
                                                          tmp_path, tmp_path_factory,
                                                          freed_reads_one):
    args = _two_fmu_host_args(tmp_path_factory, tmp_path, plant_fmu_path, controller_fmu_path)
    r = subprocess.run(args, capture_output=True, text=True, env=freed_reads_one, timeout=300)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])


FMPY_HOST = textwrap.dedent("""
    import sys
    from cosim.engine.fmu_instance import FmuInstance
    for i in range(3):  # each instance extracts and loads its own copy of the binary
        with FmuInstance(sys.argv[1], f"i{i}") as inst:
            inst.setup(0.0); inst.enter_initialization(); inst.exit_initialization()
            inst.step(0.0, 86400.0)
    print("stepped")
""")


@pytest.mark.parametrize("name", ["plant", "controller"])
def test_fmpy_host_exit_uses_no_freed_memory(name, plant_fmu_path, controller_fmu_path,
                                             freed_reads_one):
    path = plant_fmu_path if name == "plant" else controller_fmu_path
    r = subprocess.run([sys.executable, "-c", FMPY_HOST, str(path)], capture_output=True,
                       text=True, env=freed_reads_one, timeout=300)
    assert (r.returncode, r.stdout.strip()) == (0, "stepped"), r.stderr[-2000:]
