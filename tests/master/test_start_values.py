"""Parameters as a user types them: an array in one --set, a TOML or SSV file of start
values, each the same run as the element-by-element --set, and every mistake one line."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from cosim.engine import closed_loop
from cosim.cli import parser
from cosim.cli.common import load
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.start_values import read_start_values, write_ssv

K1 = [0.02, 0.021, 0.022, 0.023, 0.024, 0.025]


def setup_of(*args):
    """The loop's set-up of ``cosim run ARGS`` (the command line, parsed as cosim does)."""
    return closed_loop.prepare(load(parser().parse_args(["run", *args])))


def elementwise():
    return [a for i, k in enumerate(K1) for a in ("--set", f"controller.K1[{i + 1}]={k}")]


def test_an_array_in_one_set_is_its_elements():
    one = setup_of("--set", "controller.K1=" + ",".join(map(str, K1)))
    each = setup_of(*elementwise())
    assert one.controller_overrides == each.controller_overrides
    assert [one.controller_params[f"K1[{i + 1}]"] for i in range(6)] == K1


@pytest.mark.parametrize("value, says", [
    ("0.02,0.02", "K1 has 6 elements (K1[1] .. K1[6]); got 2 values"),
    ("1", "give all 6, controller.K1=V1,V2,..., or one element"),
])
def test_a_wrong_count_names_the_arrays_size(value, says):
    with pytest.raises(ScenarioError, match=says.replace("[", r"\[").replace("]", r"\]")
                       .replace(".", r"\.").replace("(", r"\(").replace(")", r"\)")):
        setup_of("--set", f"controller.K1={value}")


def test_a_list_for_a_number_is_refused():
    with pytest.raises(ScenarioError, match="plant.diffusivity takes one number"):
        setup_of("--set", "plant.diffusivity=1,2")


def test_toml_and_ssv_start_values_are_the_same_parameters_and_set_wins(tmp_path):
    toml = tmp_path / "values.toml"
    toml.write_text("[plant]\ndiffusivity = 0.013\n[controller]\nK1 = "
                    + json.dumps(K1) + "\nl = -0.5\n")
    ssv = write_ssv(tmp_path / "values.ssv", read_start_values(toml))
    want = setup_of(*elementwise(), "--set", "plant.diffusivity=0.013",
                    "--set", "controller.l=-0.5")
    for path in (toml, ssv):
        got = setup_of("--start-values", str(path))
        assert got.controller_overrides == want.controller_overrides, path.suffix
        assert got.plant_params == want.plant_params
    over = setup_of("--start-values", str(ssv), "--set", "controller.K1[2]=0.5",
                    "--set", "plant.diffusivity=0.02")
    assert over.controller_params["K1[2]"] == 0.5 and over.controller_params["K1[3]"] == K1[2]
    assert over.plant_params.diffusivity == 0.02


@pytest.mark.parametrize("text, suffix, says", [
    ("[controller]\ngama10 = 1.0\n", ".toml", "did you mean gamma10"),
    ("[plant]\ndifusivity = 1.0\n", ".toml", "not a parameter of the plant FMU; did you mean "
                                            "diffusivity"),
    ("[plant]\ndiffusivity = 'x'\n", ".toml", "expected a finite number"),
    ("[wells]\nQ = 1.0\n", ".toml", "expected only"),
    ("<a/>", ".ssv", "not an SSV file"),
    ("not xml", ".ssv", "not XML"),
    ('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
     '<ssv:Parameters><ssv:Parameter name="plant.diffusivity"><ssv:Real value="nan"/>'
     '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>', ".ssv", "not a finite"),
    ('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
     '<ssv:Parameters><ssv:Parameter name="diffusivity"><ssv:Real value="1"/>'
     '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>', ".ssv", "expected plant.NAME"),
    ("x = 1", ".json", "expected a .toml or an .ssv"),
])
def test_a_bad_start_values_file_is_one_line_naming_it(tmp_path, text, suffix, says):
    path = tmp_path / f"values{suffix}"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=says) as e:
        setup_of("--start-values", str(path))
    assert "\n" not in str(e.value) and "values" in str(e.value)


def test_the_user_guides_commands_run_and_agree(tmp_path, fmu_dir):
    """As the user guide shows them: an array --set and a TOML start-values file, each a
    30-day run whose results equal the element-by-element --set's bit for bit."""
    toml = tmp_path / "gains.toml"
    toml.write_text("[controller]\nK1 = " + json.dumps(K1) + "\n")
    runs = {"each": elementwise(), "array": ["--set", "controller.K1=" + ",".join(map(str, K1))],
            "file": ["--start-values", str(toml)]}
    for name, extra in runs.items():
        done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--stop", "30d",
                               "--no-plots", "--quiet", "--fmus", str(fmu_dir), "--out",
                               str(tmp_path / name), *extra], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    csv = {n: (tmp_path / n / "results.csv").read_bytes() for n in runs}
    assert csv["array"] == csv["each"] and csv["file"] == csv["each"]
    s = json.loads((tmp_path / "file" / "summary.json").read_text())
    assert s["overrides"] == {f"controller.K1[{i + 1}]": k for i, k in enumerate(K1)}


@pytest.mark.long  # over 5 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_cosim_ssp_writes_start_values_that_run_back_as_the_same_run(tmp_path, fmu_dir):
    """As the user guide shows it: the SSV of a scenario with an override holds every
    parameter of both FMUs, and a run from it equals the run with the override."""
    from fmpy import read_model_description

    def cli(*args):
        done = subprocess.run([sys.executable, "-m", "cosim.cli", *args, "--fmus",
                               str(fmu_dir)], capture_output=True, text=True, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        return done
    cli("ssp", "--set", "controller.l=-0.5", "--ssv", "start.ssv")
    values = read_start_values(tmp_path / "start.ssv")
    assert values["controller"]["l"] == -0.5
    for section, model in (("plant", "ReservoirPlant"), ("controller", "SuperTwistingController")):
        md = read_model_description(str(next(fmu_dir.glob(f"**/{model}.fmu"))))
        assert set(values[section]) == {v.name for v in md.modelVariables
                                        if v.causality == "parameter"}
    for name, extra in (("file", ["--start-values", "start.ssv"]),
                        ("set", ["--set", "controller.l=-0.5"]), ("default", [])):
        cli("run", "--stop", "10d", "--no-plots", "--quiet", "--out", name, *extra)
    csv = {n: (tmp_path / n / "results.csv").read_bytes() for n in ("file", "set", "default")}
    assert csv["file"] == csv["set"] != csv["default"]
