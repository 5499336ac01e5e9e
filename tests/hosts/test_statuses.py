"""The FMI status of every refusal, as a C host sees it: ``script_host.c`` (compiled here)
loads each FMU's binary with dlopen(RTLD_LOCAL) in a process with no environment
variables, instantiates it with loggingOn = false, and runs a script of calls; each call's
status is compared with FMI 2.0's:

* a refused call returns fmi2Error (never fmi2OK with a logged error), its reason reaches
  the host's logger although logging is off, and the instance goes on after a correct
  call or fmi2Reset;
* a step that can be retried returns fmi2Discard with fmi2Terminated = false, and the
  retry (other inputs, a shorter step) returns fmi2OK;
* a bad state blob is refused at fmi2DeSerializeFMUstate.
"""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest

from tests.hosts.test_c_host import _compile

SCRIPT_HOST = Path(__file__).with_name("script_host.c")
DAY = 86400.0


@pytest.fixture(scope="module")
def script_host(tmp_path_factory):
    return _compile(SCRIPT_HOST, tmp_path_factory)


class Fmu:
    """An unpacked FMU and its value references by name."""

    def __init__(self, path: Path, folder: Path):
        md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.identifier, self.guid = md.coSimulation.modelIdentifier, md.guid
        self.folder = folder
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)


@pytest.fixture(scope="module")
def fmus(plant_fmu_path, controller_fmu_path, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("status_fmus")
    return {"plant": Fmu(plant_fmu_path, tmp / "plant"),
            "controller": Fmu(controller_fmu_path, tmp / "controller")}


def run(host, fmu: Fmu, script: list[tuple[str, str]]):
    """Run ``script`` [(command, expected status)], with ``{name}`` in a command replaced
    by that variable's value reference; return (the statuses, values, stderr)."""
    names = {k.replace("[", "_").replace("]", "").replace(",", "_"): v
             for k, v in fmu.vr.items()}  # Q[1] -> {Q_1}
    commands = [cmd.format(**names) for cmd, _ in script]
    r = subprocess.run([str(host), str(fmu.folder), fmu.identifier, fmu.guid, *commands],
                       capture_output=True, text=True, env={}, timeout=300)
    assert r.returncode == 0, (r.returncode, r.stdout[-2000:], r.stderr[-3000:])
    lines = r.stdout.splitlines()
    assert lines[0] == "instantiate OK", r.stderr[-2000:]
    got = [line.split(" ") for line in lines[1:]]
    statuses = [g[1] for g in got]
    expected = [status for _, status in script]
    assert len(statuses) == len(expected), (r.stdout, r.stderr[-2000:])
    for (cmd, want), g in zip(script, got):
        assert g[1] == want, (cmd, g, r.stderr[-3000:])
    return got, r.stderr


INIT = [("setup:0", "OK"), ("enter", "OK"), ("exit", "OK")]


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("[Error]")]


@pytest.mark.parametrize("fmu_name, name, value, command", [
    ("plant", "diffusivity", -1, "setr"),
    ("plant", "refinement", 99, "seti"),
    ("controller", "l", 0.5, "setr"),
    ("controller", "K1_1", -1, "setr"),
])
def test_invalid_parameters_are_errors_until_reset(script_host, fmus, fmu_name, name, value,
                                                   command):
    fmu = fmus[fmu_name]
    output = "y_u_1" if fmu_name == "plant" else "Q_1"
    got, stderr = run(script_host, fmu, [
        ("setup:0", "OK"), (f"{command}:{{{name}}}:{value}", "OK"), ("enter", "OK"),
        ("exit", "Error"),                       # the parameters are checked here
        (f"step:0:{DAY}", "Error"),              # and every later step says why
        ("terminated", "OK"),
        ("reset", "OK"), *INIT, (f"step:0:{DAY}", "OK"), (f"getr:{{{output}}}", "OK"),
    ])
    errors = _errors(stderr)
    label = "K1" if name == "K1_1" else name
    assert len(errors) == 2 and "invalid parameters" in errors[0], stderr
    assert label in errors[0] and "error state" in errors[1], errors
    assert got[5][2] == "0"  # not terminated: a reset recovers it


@pytest.mark.parametrize("fmu_name", ["plant", "controller"])
def test_calls_out_of_order_and_sets_of_outputs_are_errors(script_host, fmus, fmu_name):
    output = "y_u_1" if fmu_name == "plant" else "Q_1"
    parameter = "thickness"
    got, stderr = run(script_host, fmus[fmu_name], [
        (f"getr:{{{output}}}", "Error"),         # before initialization
        (f"step:0:{DAY}", "Error"),
        ("term", "Error"),
        ("exit", "Error"),
        ("setup:0", "OK"), ("enter", "OK"),
        ("setup:0", "Error"),                    # setupExperiment after enter
        ("enter", "Error"),
        (f"setr:{{{output}}}:1", "Error"),       # an output is never set
        ("exit", "OK"),
        ("enter", "Error"), ("exit", "Error"),
        (f"setr:{{{parameter}}}:100", "Error"),  # a fixed parameter after initialization
        (f"setr:{{{output}}}:1", "Error"),
        (f"step:{DAY}:{DAY}", "Error"),          # not at the FMU's time
        ("step:0:-1", "Error"),                 # not a step size
        (f"step:0:{DAY}", "OK"),                 # a correct call: it goes on
        ("lasttime", "OK"),
        ("cancel", "Error"), ("derivatives", "Error"),
        ("term", "OK"), ("term", "Error"), (f"step:{DAY}:{DAY}", "Error"),
        ("reset", "OK"), *INIT, (f"step:0:{DAY}", "OK"),
    ])
    assert float(got[17][2]) == DAY
    errors = _errors(stderr)
    assert len(errors) == 17, stderr  # one line per refused call, logging off
    assert "fmi2SetReal" in errors[6] and "cannot be set" in errors[6], errors[6]
    assert "fmi2SetupExperiment" in errors[4] and "initialization state" in errors[4]


@pytest.mark.parametrize("fmu_name", ["plant", "controller"])
def test_bad_state_blobs_are_errors_at_deserialization(script_host, fmus, fmu_name):
    output = "y_u_1" if fmu_name == "plant" else "Q_1"
    got, stderr = run(script_host, fmus[fmu_name], [
        *INIT, (f"step:0:{DAY}", "OK"), ("blob", "OK"),
        ("loadcut", "Error"), ("loadflip", "Error"), ("loadjunk", "Error"),
        (f"getr:{{{output}}}", "OK"),
        ("load", "OK"), (f"step:{DAY}:{DAY}", "OK"),
    ])
    errors = _errors(stderr)
    assert len(errors) == 3 and all("fmi2DeSerializeFMUstate" in e for e in errors), errors
    value = float(got[8][2])
    assert value == value  # not NaN: the refused states changed nothing


def test_plant_discards_a_retryable_step_and_takes_the_retry(script_host, fmus):
    """A non-finite input and too many sub-steps are Discard; a non-finite result from
    finite inputs (Q = 1e308) is Error (issue 23, item 4); the instance goes on after each."""
    got, stderr = run(script_host, fmus["plant"], [
        *INIT,
        ("setr:{Q_1}:nan", "OK"), (f"step:0:{DAY}", "Discard"), ("terminated", "OK"),
        ("lasttime", "OK"),
        ("setr:{Q_1}:-0.5", "OK"), (f"step:0:{DAY}", "OK"), ("terminated", "OK"),
        ("setr:{Q_1}:1e308", "OK"), (f"step:{DAY}:{DAY}", "Error"), ("terminated", "OK"),
        ("setr:{Q_1}:-0.5", "OK"), (f"step:{DAY}:{DAY}", "OK"),
        (f"step:{2 * DAY}:1e13", "Discard"),   # more sub-steps than allowed
        ("terminated", "OK"),
        (f"step:{2 * DAY}:{DAY}", "OK"),       # the smaller step is taken
        ("lasttime", "OK"), ("getr:{y_u_1}", "OK"),
    ])
    assert [got[i][2] for i in (5, 9, 12, 16)] == ["0"] * 4  # never "terminated"
    assert float(got[6][2]) == 0.0 and float(got[18][2]) == 3 * DAY
    discards = [line for line in stderr.splitlines() if line.startswith("[Discard]")]
    assert len(discards) == 2 and "Q[1] = nan" in discards[0], stderr
    assert float(got[19][2]) == float(got[19][2])


def test_controller_discards_a_nan_input_and_takes_the_retry(script_host, fmus):
    got, stderr = run(script_host, fmus["controller"], [
        *INIT,
        ("setr:{y_u_1}:nan", "OK"), (f"step:0:{DAY}", "Discard"), ("terminated", "OK"),
        ("setr:{y_u_1}:3e7", "OK"), (f"step:0:{DAY}", "OK"), ("getr:{Q_1}", "OK"),
    ])
    assert got[5][2] == "0"
    assert any("y_u[1] = nan" in line for line in stderr.splitlines()
               if line.startswith("[Discard]")), stderr


def test_reals_served_by_the_layer_follow_states_and_reset(script_host, fmus):
    """In the step phase the C layer serves fmi2GetReal and fmi2SetReal of inputs from
    the slave's own values (no Python call). What it serves must be what the slave
    steps with, and must follow fmi2SetFMUstate and fmi2Reset, which replace them."""
    got, stderr = run(script_host, fmus["plant"], [
        *INIT,
        ("setr:{Q_1}:-3", "OK"), (f"step:0:{DAY}", "OK"), ("getr:{y_u_1}", "OK"),   # 3..5
        ("save", "OK"),
        ("setr:{Q_1}:-30", "OK"), (f"step:{DAY}:{DAY}", "OK"), ("getr:{y_u_1}", "OK"),
        ("restore", "OK"), ("getr:{y_u_1}", "OK"), ("getr:{Q_1}", "OK"),          # 10..12
        (f"step:{DAY}:{DAY}", "OK"), ("getr:{y_u_1}", "OK"),                     # 13, 14
        ("setr:{diffusivity}:1", "Error"),       # a parameter is not served: refused
        ("reset", "OK"), *INIT, ("getr:{Q_1}", "OK"), ("getr:{y_u_1}", "OK"),     # 20, 21
    ])
    after_one, after_big, restored = (float(got[i][2]) for i in (5, 9, 11))
    assert restored == after_one and after_big < after_one  # -30 m3/s extracts more
    assert float(got[12][2]) == -3.0          # the input restored with the state
    assert float(got[14][2]) < after_one      # stepped on from the restored state
    assert float(got[20][2]) == 0.0 and float(got[21][2]) > after_one  # fresh: u0
    assert len(_errors(stderr)) == 1 and "diffusivity" in _errors(stderr)[0]
