"""Instances and states: many instances in one process, two at once, states that move
between instances, and blobs that must never be trusted."""
from __future__ import annotations

import json
import pickle
import subprocess
import sys
import textwrap

import fmpy
import numpy as np
import pytest

from cosim.engine.fmu_instance import FmuCallError, FmuInstance

CYCLE = textwrap.dedent("""
    import json, resource, sys
    from cosim.engine.fmu_instance import FmuInstance
    path, n = sys.argv[1], int(sys.argv[2])

    def started(name):
        inst = FmuInstance(path, name)
        inst.setup(0.0); inst.enter_initialization(); inst.exit_initialization()
        inst.step(0.0, 86400.0)
        return inst

    def current_kb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize() // 1024

    # what one more live instance costs once the first has loaded everything shared
    first = started("first")
    before = current_kb()
    second = started("second")
    instance_kb = current_kb() - before
    second.close(); first.close()
    rss, paths = [], []
    for i in range(n):
        started(f"i{i}").close()
        rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        paths.append(len(sys.path))
    print(json.dumps({"rss_kb": rss, "sys_path": paths, "instance_kb": instance_kb}))
""")


@pytest.mark.long
@pytest.mark.parametrize("fmu", ["plant", "controller"])
def test_instantiate_and_free_100_times_in_one_process(fmu, plant_fmu_path,
                                                       controller_fmu_path):
    """pythonfmu issues #213, #228, #222: repeated instantiation in one host. A clean
    exit (no crash at interpreter shutdown), memory that stops growing, and sys.path that
    does not grow with every instance.

    "Stops growing" is measured against what the failure would cost: an instance that is
    not freed keeps what a second live instance adds to the resident set (measured in the
    same process; about 0.5-0.9 MB here). Over the last 50 cycles the peak resident set
    may grow by less than a quarter of that per cycle: a leaked instance per cycle is 4x
    above the bound, allocator churn (a few % of an instance per cycle) well below it."""
    path = plant_fmu_path if fmu == "plant" else controller_fmu_path
    r = subprocess.run([sys.executable, "-c", CYCLE, str(path), "100"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    rss = np.array(out["rss_kb"])
    assert out["instance_kb"] > 0, out["instance_kb"]
    assert rss[-1] - rss[49] < 50 * out["instance_kb"] / 4, (rss, out["instance_kb"])
    assert out["sys_path"][-1] == out["sys_path"][0]


SCRIPT_GLOBALS = textwrap.dedent("""
    import gc, sys
    import fmpy
    from cosim.engine.fmu_instance import FmuInstance

    def held_and_count(g):
        # references that objects hold to g; g's count less the argument and the name g
        held = 0
        for holder in gc.get_referrers(g):
            for x in gc.get_referents(holder):
                held += x is g
        return held, sys.getrefcount(g) - 2

    path = sys.argv[1]
    name = fmpy.read_model_description(path).coSimulation.modelIdentifier
    for i in range(3):
        with FmuInstance(path, f"i{i}") as inst:
            inst.setup(0.0)
        print(*held_and_count(sys.modules[name].__dict__))
""")


@pytest.mark.parametrize("fmu", ["plant", "controller"])
def test_the_fmu_scripts_globals_count_every_reference_held(fmu, plant_fmu_path,
                                                            controller_fmu_path):
    """pythonfmu 0.7 releases the FMU script's globals at every fmi2Instantiate without
    owning them (fmi_facade/build.py). Whatever makes up for it must leave the dict's
    reference count at least the number of references that objects hold to it: with one
    fewer, the holders' release frees the dict while it is used. A list of extra
    references failed exactly that (after 1, 2 and 3 instances objects held 3, 4 and 5
    references to a dict that counted 3) and wrote into the freed dict at interpreter
    exit."""
    path = plant_fmu_path if fmu == "plant" else controller_fmu_path
    r = subprocess.run([sys.executable, "-c", SCRIPT_GLOBALS, str(path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    for line in r.stdout.splitlines():
        held, count = map(int, line.split())
        assert held <= count, (held, count)


def _started(path, name):
    inst = FmuInstance(path, name)
    inst.setup(0.0)
    inst.enter_initialization()
    inst.exit_initialization()
    return inst


def test_two_controllers_at_once_are_independent(controller_fmu_path):
    a, b = _started(controller_fmu_path, "a"), _started(controller_fmu_path, "b")
    try:
        ins = [v.name for v in a.description.modelVariables if v.causality == "input"]
        for inst, pressure in ((a, 30e6), (b, 20e6)):
            inst.set({n: pressure for n in ins if n.startswith("y_u")})
        for k in range(5):
            a.step(k * 86400.0, 86400.0)
            b.step(k * 86400.0, 86400.0)
        qa, qb = a.get(["Q[1]"]), b.get(["Q[1]"])
        solo = _started(controller_fmu_path, "solo")
        solo.set({n: 30e6 for n in ins if n.startswith("y_u")})
        for k in range(5):
            solo.step(k * 86400.0, 86400.0)
        assert np.array_equal(solo.get(["Q[1]"]), qa) and not np.array_equal(qa, qb)
        solo.close()
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("fmu", ["plant", "controller"])
def test_serialized_state_continues_in_another_instance_bitwise(fmu, plant_fmu_path,
                                                                controller_fmu_path):
    path = plant_fmu_path if fmu == "plant" else controller_fmu_path
    out = [v.name for v in fmpy.read_model_description(str(path)).modelVariables
           if v.causality == "output" and v.type == "Real"]
    with FmuInstance(path, "first") as first, FmuInstance(path, "second") as second:
        for inst in (first, second):
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
        first.set({"Q[1]": -0.5} if fmu == "plant" else {"y_u[1]": 30e6})
        for k in range(3):
            first.step(k * 86400.0, 86400.0)
        second.set_state_bytes(first.get_state_bytes())
        for k in range(3, 6):
            first.step(k * 86400.0, 86400.0)
            second.step(k * 86400.0, 86400.0)
        assert np.array_equal(first.get(out), second.get(out))


def test_foreign_truncated_and_pickled_blobs_are_refused_and_never_run(
        plant_fmu_path, controller_fmu_path, tmp_path):
    marker = tmp_path / "executed"

    class Exploit:
        def __reduce__(self):
            return (open, (str(marker), "w"))
    with FmuInstance(plant_fmu_path, "p") as plant, \
            FmuInstance(controller_fmu_path, "c") as controller:
        for inst in (plant, controller):
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
        good = plant.get_state_bytes()
        cases = {
            "belongs to model 'ReservoirPlant'": (controller, good),
            "checksum mismatch": (plant, good[:-40] + good[-32:]),
            "bad magic": (plant, pickle.dumps(Exploit())),
            "bad magic ": (plant, b""),
        }
        for message, (inst, blob) in cases.items():
            with pytest.raises(FmuCallError, match=message.strip()) as refused:
                inst.set_state_bytes(blob)
            assert refused.value.status == "Error" and not refused.value.from_log
            assert "fmi2DeSerializeFMUstate" in str(refused.value), refused.value
        assert not marker.exists()
        plant.step(0.0, 86400.0)  # both still work
        controller.step(0.0, 86400.0)
