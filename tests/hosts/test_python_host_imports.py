"""Issue 23, item 14: in a Python host, our FMU neither changes nor depends on what the
host's imports resolve to. pythonfmu puts the FMU's resources/ first on sys.path; its
packages live there under a private name (fmi_facade.private_names), so the host's
`import reservoir` after loading the FMU is still the installed one, and a host's own
`reservoir` imported first does not become the FMU's."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

LOAD_AND_STEP = textwrap.dedent("""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    unzipped = extract(sys.argv[1])
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="i",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode(); fmu.exitInitializationMode()
    fmu.doStep(0.0, 86400.0)
""")

AFTER = "import sys\n" + LOAD_AND_STEP + textwrap.dedent("""
    import fmi_facade.native, pythonfmu, reservoir
    from pythonfmu import FmuBuilder  # the builder, which the FMU's copy leaves out
    for m in (fmi_facade.native, pythonfmu, reservoir):
        assert not m.__file__.startswith(str(unzipped)), m.__file__
    assert fmi_facade.native.SOURCE.is_file()  # the FMU's copy ships no C source
    fmu.terminate(); fmu.freeInstance()
    print("installed")
""")

BEFORE = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[2])
    import fmi_facade, reservoir  # the host's own packages of these names
    assert fmi_facade.DECOY and reservoir.DECOY
""") + LOAD_AND_STEP + textwrap.dedent("""
    assert sys.modules["reservoir"].DECOY and sys.modules["fmi_facade"].DECOY
    # nothing of the FMU's came from (or went under) the host's names
    public = [m for m in sys.modules if m.split(".")[0] in ("fmi_facade", "reservoir",
                                                             "plant_fmu", "controller_fmu")]
    assert sorted(public) == ["fmi_facade", "reservoir"], public
    fmu.terminate(); fmu.freeInstance()
    print("own")
""")


@pytest.fixture(params=["plant", "controller"])
def fmu_path(request, plant_fmu_path, controller_fmu_path):
    return plant_fmu_path if request.param == "plant" else controller_fmu_path


def test_a_host_imports_its_installed_packages_after_loading_the_fmu(fmu_path):
    r = subprocess.run([sys.executable, "-c", AFTER, str(fmu_path)], capture_output=True,
                       text=True, timeout=300)
    assert (r.returncode, r.stdout.strip()) == (0, "installed"), r.stderr[-3000:]


def test_the_fmu_runs_its_own_code_beside_a_hosts_packages_of_the_same_names(fmu_path,
                                                                            tmp_path):
    for name in ("fmi_facade", "reservoir"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("DECOY = True\n")
    r = subprocess.run([sys.executable, "-c", BEFORE, str(fmu_path), str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert (r.returncode, r.stdout.strip()) == (0, "own"), r.stderr[-3000:]
