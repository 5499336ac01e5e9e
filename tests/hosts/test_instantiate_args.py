"""Bad arguments through a C host (``args_host.c``, compiled here) run with no environment
but a PATH to this environment's Python, as ``env -i PATH=...`` does; each FMU's binary
is loaded with dlopen(RTLD_LOCAL).

* fmi2Instantiate returns NULL with one log line for every bad argument, and an instance
  for every form of a good resource location; pythonfmu alone crashed the host (SIGSEGV,
  or an abort in std::string) for 11 of these variants and ran the other FMU's model for
  another FMU's resources, or another build's Python for another build's.
* Every other fmi2 function refuses a null pointer or string (fmi2Error), a component
  that is not a live one of ours (fmi2Fatal, without reading it) and an FMUstate that is
  not a live one of the instance (fmi2Error), and the instance goes on afterwards.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest

from tests.hosts.test_c_host import _compile

ARGS_HOST = Path(__file__).with_name("args_host.c")

#: variant -> what the one log line of a refusal says (None: an instance)
VARIANTS = {
    "good": None,
    "oneslash": None,                # file:/path
    "localhost": None,               # file://localhost/path
    "encoded": None,                 # resource%73
    "slash": None,                   # a trailing slash
    "noscheme": None,                # a plain absolute path, as pythonfmu takes it
    "missing": "cannot be read",
    "notdir": "is not a folder",
    "http": "is not a file: URI",
    "remote": "names another host",
    "badescape": "invalid %-escape",
    "empty": "resource location is empty",
    "nulluri": "resource location is null",
    "nullname": "instance name is null",
    "emptyname": "instance name is blank",
    "nullguid": "GUID is null",
    "wrongguid": "is not this FMU's",
    "nullcallbacks": "callback functions with a logger are required",
    "nulllogger": "callback functions with a logger are required",
    "modelexchange": "only co-simulation",
    "otherres": "holds the resources of {other}, not of {identifier}",
}

#: case -> status (args_host.c's call())
CALLS = {
    # no component: fmi2Fatal, as there is no instance to log with (every function)
    **{f"null:{f}": "Fatal" for f in (
        "setup", "enter", "exit", "terminate", "reset", "debug", "getreal", "setreal",
        "getinteger", "setinteger", "getboolean", "setboolean", "getstring", "setstring",
        "step", "cancel", "getstate", "setstate", "freestate", "statesize", "serialize",
        "deserialize", "directional", "inputderivatives", "outputderivatives", "status",
        "realstatus", "integerstatus", "booleanstatus", "stringstatus")},
    "null:free": "done", "junk:free": "done", "junk:step": "Fatal", "junk:getreal": "Fatal",
    "debug:nullarray": "Error", "debug:nullstring": "Error", "debug:none": "OK",
    **{f"{call}:{arg}": "Error"
       for call in ("getreal", "setreal", "getinteger", "setinteger", "getboolean",
                    "setboolean", "getstring", "setstring")
       for arg in ("nullvr", "nullvalue")},
    "getreal:none": "OK", "setstring:nullstring": "Error",
    **{f"{kind}status:null": "Error" for kind in ("", "real", "integer", "boolean", "string")},
    "directional:null": "Error", "inputderivatives:null": "Error",
    "outputderivatives:null": "Error",
    "getstate:null": "Error", "getstate:freed": "Error", "getstate:junk": "Error",
    "setstate:null": "Error", "setstate:freed": "Error", "setstate:junk": "Error",
    "setstate:theirs": "Error",
    "freestate:null": "OK", "freestate:nullstate": "OK", "freestate:freed": "Error",
    "freestate:junk": "Error", "freestate:theirs": "Error",
    "statesize:null": "Error", "statesize:nullsize": "Error", "statesize:freed": "Error",
    "statesize:junk": "Error",
    "serialize:null": "Error", "serialize:nullbytes": "Error", "serialize:freed": "Error",
    "serialize:junk": "Error",
    "deserialize:null": "Error", "deserialize:nullbytes": "Error",
    "roundtrip": "OK", "step": "OK",       # the instance goes on
}
#: after both instances are freed (args_host.c's calls())
AFTER_FREE = {"freed:getreal": "Fatal", "freed:free": "done"}


@pytest.fixture(scope="module")
def args_host(tmp_path_factory):
    return _compile(ARGS_HOST, tmp_path_factory)


@pytest.fixture(scope="module")
def unpacked(plant_fmu_path, controller_fmu_path, tmp_path_factory):
    """name -> (folder, identifier, GUID)"""
    out = {}
    for name, path in (("plant", plant_fmu_path), ("controller", controller_fmu_path)):
        folder = tmp_path_factory.mktemp("args") / name
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        md = fmpy.read_model_description(str(path))
        out[name] = (folder, md.coSimulation.modelIdentifier, md.guid)
    return out


def run_host(host, *args) -> subprocess.CompletedProcess:
    return subprocess.run([str(host), *map(str, args)], capture_output=True, text=True,
                          env={"PATH": str(Path(sys.executable).parent)}, timeout=300)


def instantiate_outcomes(host, fmu, other):
    """(variant -> "NULL"/"INSTANCE", the log lines, the host's exit code)"""
    folder, identifier, guid = fmu
    r = run_host(host, "instantiate", folder, identifier, guid, other[0], *VARIANTS)
    got = dict(line.split(" ", 1) for line in r.stdout.splitlines())
    return got, r.stderr.splitlines(), r.returncode


def check_instantiate(host, fmu, other):
    got, log, rc = instantiate_outcomes(host, fmu, other)
    assert rc == 0 and list(got) == list(VARIANTS), (rc, got, log[-5:])
    expected = {v: "INSTANCE" if why is None else "NULL" for v, why in VARIANTS.items()}
    assert got == expected, (got, log)
    refusals = [why.format(other=other[1], identifier=fmu[1]) for why in VARIANTS.values()
                if why is not None]
    assert len(log) == len(refusals), log  # one line each, the instances log nothing
    for line, why in zip(log, refusals):
        assert f"{fmu[1]}: fmi2Instantiate: " in line and why in line, (why, line)


def check_other_build(host, fmu, tmp: Path):
    """The resources of another build of the same model (a copy whose fingerprint.txt
    differs): its Python may not match this binary's outcome struct."""
    folder, identifier, guid = fmu
    other = tmp / "rebuilt"
    shutil.copytree(folder / "resources", other / "resources")
    (other / "resources" / "fingerprint.txt").write_text("0" * 64 + "\n")
    r = run_host(host, "instantiate", folder, identifier, guid, other, "otherres")
    assert r.stdout.splitlines() == ["otherres NULL"], (r.returncode, r.stdout, r.stderr)
    assert f"holds the resources of another build of {identifier}" in r.stderr, r.stderr


def check_calls(host, fmu):
    folder, identifier, guid = fmu
    r = run_host(host, "calls", folder, identifier, guid, *CALLS)
    lines = r.stdout.splitlines()
    assert r.returncode == 0 and lines[:1] == ["instantiate OK"], (r.returncode, lines[-3:],
                                                                    r.stderr[-2000:])
    got = dict(line.split(" ", 1) for line in lines[1:])
    assert got == {**CALLS, **AFTER_FREE}, {k: v for k, v in got.items()
                                            if {**CALLS, **AFTER_FREE}.get(k) != v}
    errors = [line for line in r.stderr.splitlines() if line.startswith("[Error]")]
    assert len(errors) == list(CALLS.values()).count("Error"), r.stderr  # each says why
    for case in ("setstate:freed", "freestate:theirs", "serialize:junk"):
        call = {"setstate": "fmi2SetFMUstate", "freestate": "fmi2FreeFMUstate",
                "serialize": "fmi2SerializeFMUstate"}[case.split(":")[0]]
        assert any(call in e and "not a live state of this instance" in e for e in errors)
    assert any("category 0 is a null string" in e for e in errors)
    assert any("fmi2SetString: value 0" in e and "null string" in e for e in errors)


@pytest.mark.parametrize("name, other", [("plant", "controller"), ("controller", "plant")])
def test_instantiate_returns_null_for_every_bad_argument(args_host, unpacked, name, other):
    check_instantiate(args_host, unpacked[name], unpacked[other])


def test_another_builds_resources_are_refused(args_host, unpacked, tmp_path):
    check_other_build(args_host, unpacked["plant"], tmp_path)


@pytest.mark.parametrize("name", ["plant", "controller"])
def test_every_call_refuses_bad_pointers_and_states_and_goes_on(args_host, unpacked, name):
    check_calls(args_host, unpacked[name])
