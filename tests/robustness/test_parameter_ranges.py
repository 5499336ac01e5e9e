"""Every FMU parameter has a physical range, declared as min/max in the modelDescription
and refused at fmi2ExitInitializationMode with fmi2Error (issue 23, item 4).

Before the ranges, 1e308 for diffusivity, initial_pressure, background_rate or
gamma1_max initialised, and then every doStep returned fmi2Discard with fmi2Terminated
false: fmpy's simulate_fmu retried the same step forever (so did gamma2). A diffusivity
of 1e14..1e25 m2/s stepped "OK" to pressures from -53 MPa to 1e-62 Pa where a reservoir
without wells keeps its 35 MPa.

Three parts of the contract, each checked independently of the numbers in the tables:

* the ranges admit every study the project ships, collected from the code that runs
  them: every built-in scenario as :func:`cosim.engine.closed_loop.prepare` hands it to the
  master, the extremes of each scenario's sweep, the variants of
  benchmarks/design_choices.py, every refinement level PlantParameters accepts, the
  Q_max lists of ``cosim study rate-limit`` and ``frontier``, the W bounds of the W
  search, and the pressure limits PlantParameters accepts;
* inside the ranges the plant is right: at every corner of its range (one parameter at
  its min or max, and the largest diffusivity with the longest sub-step) a reservoir
  without wells keeps its initial pressure and rate, and wells move the mean pressure by
  exactly H sum(Q) / (beta h A) (A by the shoelace formula from the geometry file);
* outside them the FMU refuses at initialisation, naming the parameter, so no host loops
  on a Discard (fmpy's simulate_fmu in a fresh interpreter, with a timeout).
"""
from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.fmu_instance import FmuCallError, FmuInstance
from reservoir.geometry import DEFAULT_GEOMETRY
from reservoir.parameters import PRESSURE_LIMIT_MAX, PlantParameters
from tests.robustness.test_fuzz import _outline_area_m2

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = str(DEFAULT_GEOMETRY)
DAY = 86400.0


def _declared(inst: FmuInstance) -> dict[str, tuple[float, float]]:
    """(min, max) of every parameter, as the FMU's modelDescription.xml declares them."""
    return {v.name: (float(v.min) if v.min is not None else None,
                     float(v.max) if v.max is not None else None)
            for v in inst.description.modelVariables if v.causality == "parameter"}


@pytest.fixture(scope="module")
def instances(plant_fmu_path, controller_fmu_path):
    with FmuInstance(plant_fmu_path, "plant") as plant, \
            FmuInstance(controller_fmu_path, "controller") as controller:
        yield {"plant": plant, "controller": controller}


def _initialise(inst: FmuInstance, overrides: dict) -> None:
    inst.reset()
    inst.setup(0.0)
    inst.set(overrides)
    inst.enter_initialization()
    inst.exit_initialization()


@pytest.mark.parametrize("fmu", ["plant", "controller"])
def test_every_parameter_declares_a_finite_range_around_its_start(instances, fmu):
    inst = instances[fmu]
    for v in inst.description.modelVariables:
        if v.causality != "parameter":
            continue
        assert v.min is not None and v.max is not None, v.name
        lo, hi = float(v.min), float(v.max)
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= float(v.start) <= hi, v.name


def test_every_parameter_of_every_fmu_table_declares_its_range():
    """The signals FMU included (it has no parameters today), and every geometry's table,
    since all come from the same rows."""
    from cosim.engine.fmu_docs import readme_tables
    for path, table in readme_tables().items():
        for v in table().rows:
            if v.causality == "parameter":
                assert v.min is not None and v.max is not None, (path.parent.name, v.name)


def test_the_controllers_nominal_plant_has_the_plants_ranges():
    from controller_fmu.table import RANGES as CONTROLLER
    from plant_fmu.fmu import RANGES as PLANT
    for nominal, plant in {"beta0": "compressibility", "beta": "compressibility",
                           "thickness": "thickness", "gamma1_max": "gamma1_max",
                           "R0star": "background_rate"}.items():
        assert CONTROLLER[nominal] == PLANT[plant], nominal


# ----- the shipped studies -----------------------------------------------------------------

def _benchmark(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _prepared(label: str, scenario, studies: list) -> None:
    from cosim.engine.closed_loop import prepare
    from cosim.scenarios.scenario import ScenarioError
    try:
        setup = prepare(scenario)
    except ScenarioError as exc:
        # W = 1 for the paper's geometry: refused before any FMU is loaded, by the law
        assert "W = 1" in label and "rank" in str(exc), (label, exc)
        return
    studies.append((label, dict(setup.plant_overrides), dict(setup.controller_overrides),
                    setup.geometry))


def _quick_search(B0, pattern, starts=24, seed=0):
    """The W search from one start instead of 24: still a W within its bounds, in a
    fraction of the time (three searches took 37 s here)."""
    from controller_fmu.weights import optimise_weights
    return optimise_weights(B0, pattern, starts=1, seed=seed)


@pytest.fixture(scope="module")
def shipped_studies():
    """(label, plant parameters, controller parameters, geometry file) of every study the
    project ships, as the master would set them."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("cosim.engine.closed_loop.optimise_weights", _quick_search)
        return _shipped_studies()


def _shipped_studies() -> list:
    from cosim.studies.frontier import DEFAULT_LIMITS as FRONTIER_LIMITS
    from cosim.scenarios.reader import builtin_scenarios, load_scenario
    from cosim.studies.study import DEFAULT_LIMITS as RATE_LIMITS
    from cosim.studies.sweep import sample_scenario
    from controller_fmu.weights import LOWER, UPPER
    studies: list = []
    for name in builtin_scenarios():
        s = load_scenario(name)
        _prepared(name, s, studies)
        for factor in (-1.0, 1.0):  # the sweep's corners, every parameter at once
            f = {p: 1.0 + factor * r for p, r in s.sweep.items()}
            _prepared(f"{name} sweep {f}", sample_scenario(s, f), studies)
            for p, r in s.sweep.items():  # and one at a time
                one = {q: 1.0 for q in s.sweep} | {p: 1.0 + factor * r}
                _prepared(f"{name} sweep {p} x {one[p]}", sample_scenario(s, one), studies)
    design = _benchmark("design_choices")
    for name in ("scenario-1", "scenario-2"):
        for label, s in design.variants(load_scenario(name)):
            _prepared(f"design_choices {name}: {label}", s, studies)
    for level in range(10):
        try:
            PlantParameters(refinement=level)
        except ValueError:
            continue
        studies.append((f"refinement {level}", {"refinement": float(level)}, {}, DEFAULT))
    for q in {*RATE_LIMITS, *FRONTIER_LIMITS} - {None}:
        studies.append((f"Q_max {q}", {}, {"rate_limit": 1.0, "Q_max": q}, DEFAULT))
    # the W search's bounds, alternating over row 1 (constant on a region would be singular)
    studies.append(("W search bounds", {},
                    {f"W[1,{j}]": (LOWER, UPPER)[j % 2] for j in range(1, 30)}, DEFAULT))
    studies.append(("pressure limits", {"u_lower": 0.0, "u_upper": PRESSURE_LIMIT_MAX}, {},
                    DEFAULT))
    return studies


@pytest.mark.long  # the shipped-studies fixture: 13 s on 2 cores (the W searches)
def test_the_shipped_studies_cover_what_the_ranges_must_admit(shipped_studies):
    labels = " | ".join(study[0] for study in shipped_studies)
    for expected in ("scenario-2-optimal sweep", "diffusivity / 100", "refinement 6",
                     "Q_max 100", "gains in hours"):
        assert expected in labels, expected


@pytest.mark.long  # the shipped-studies fixture: 13 s on 2 cores (the W searches)
def test_every_shipped_study_lies_within_the_declared_ranges(instances, shipped_studies):
    declared = {fmu: _declared(instances[fmu]) for fmu in instances}
    for label, plant, controller, _ in shipped_studies:
        for fmu, overrides in (("plant", plant), ("controller", controller)):
            for name, value in overrides.items():
                lo, hi = declared[fmu][name]
                assert lo <= value <= hi, (label, fmu, name, value, (lo, hi))


def _slave_classes(geometry: str) -> dict:
    """The FMUs' slave classes for the scenario's geometry (their own FMUs carry it)."""
    from controller_fmu.fmu import SuperTwistingController
    from plant_fmu.fmu import ReservoirPlant
    if Path(geometry) == Path(DEFAULT):
        return {"plant": ReservoirPlant, "controller": SuperTwistingController}
    raw = Path(geometry).read_bytes()
    return {"plant": ReservoirPlant.for_geometry(raw),
            "controller": SuperTwistingController.for_geometry(raw)}


def _refusal(cls, overrides: dict) -> str | None:
    """Why the slave refuses to initialise with ``overrides``, or None."""
    slave = cls(instance_name="ranges")
    table = slave.TABLE
    slave.setup_experiment(0.0)
    for name, value in overrides.items():
        vr = table.vr(name)
        if table.rows[vr].type == "Integer":
            slave.set_integer([vr], [int(value)])
        else:
            slave.set_real([vr], [float(value)])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return None if slave.phase == "step" else slave.error or slave.phase


@pytest.mark.long  # the shipped-studies fixture: 13 s on 2 cores (the W searches)
def test_the_fmus_accept_every_shipped_study(shipped_studies):
    """Each FMU's own slave, initialised for real, except meshes finer than level 1 (a
    level-6 mesh has 1.8 million triangles; its level is checked against the declaration
    above). The slaves run in this process, so a scenario with its own geometry needs no
    FMU built for it."""
    classes = {}
    for label, plant, controller, geometry in shipped_studies:
        if plant.get("refinement", 0) > 1:
            continue
        if geometry not in classes:
            classes[geometry] = _slave_classes(geometry)
        for fmu, overrides in (("plant", plant), ("controller", controller)):
            problem = _refusal(classes[geometry][fmu], overrides)
            assert problem is None, (label, fmu, problem)


# ----- inside the ranges: the plant is right at every corner ------------------------------

def _plant_corners(inst: FmuInstance) -> list[dict]:
    declared = _declared(inst)
    corners = [{name: bound} for name, bounds in declared.items() if name != "refinement"
               for bound in bounds]
    corners += [{"diffusivity": c, "max_step": declared["max_step"][1]}
                for c in declared["diffusivity"]]
    valid = []
    for corner in corners:
        try:
            PlantParameters(**corner)  # a joint condition (u_lower < u_upper) may refuse it
        except ValueError:
            continue
        valid.append(corner)
    return valid


def test_the_plant_is_right_at_every_corner_of_its_ranges(instances):
    inst = instances["plant"]
    names = [v.name for v in inst.description.modelVariables if v.causality == "output"]
    wells = inst.group([v.name for v in inst.description.modelVariables
                        if v.causality == "input"])
    outputs = inst.group(names)
    at = {n: names.index(n) for n in ("u_mean", "u_min", "u_max", "R_mean", "events")}
    corners = _plant_corners(inst)
    assert len(corners) >= 20
    for corner in corners:
        _initialise(inst, corner)
        u0, R0, beta, h, max_step = inst.get(["initial_pressure", "background_rate",
                                              "compressibility", "thickness", "max_step"])
        # one sub-step of max_step, the longest one; 1000 of them where max_step is tiny (a
        # step below 1 ms then leaves the state as it is, which the checks also allow)
        H = min(max(max_step, DAY), 1000 * max_step)
        wells.set(np.zeros(wells.n))
        inst.step(0.0, H)
        y = outputs.get().copy()
        for n in ("u_mean", "u_min", "u_max"):  # no wells: nothing moves
            assert y[at[n]] == pytest.approx(u0, rel=1e-9, abs=1e-3), (corner, n, y[at[n]])
        assert y[at["R_mean"]] == pytest.approx(R0, rel=1e-9), corner
        wells.set(np.full(wells.n, -1.0))
        inst.step(H, H)
        z = outputs.get().copy()
        assert np.all(np.isfinite(z)), corner
        expected = -wells.n * H / (beta * h * _outline_area_m2())
        assert z[at["u_mean"]] - y[at["u_mean"]] == pytest.approx(expected, rel=1e-9,
                                                                   abs=1e-4), corner
        assert z[at["R_mean"]] > 0 and z[at["events"]] >= y[at["events"]], corner


# ----- outside them: refused at initialisation, no host loops ------------------------------

LOOPED = ["diffusivity", "initial_pressure", "background_rate", "gamma1_max"]


@pytest.mark.parametrize("name, value", [(n, 1e308) for n in LOOPED]
                         + [("diffusivity", 1e14), ("diffusivity", 1e18),
                            ("diffusivity", 1e25)])
def test_a_value_beyond_the_range_is_refused_at_initialisation(instances, name, value):
    inst = instances["plant"]
    with pytest.raises(FmuCallError, match=f"invalid parameters: {name} ") as refused:
        _initialise(inst, {name: value})
    assert refused.value.status == "Error" and "range" in str(refused.value)
    with pytest.raises(FmuCallError, match=f"error state: invalid parameters: {name}") as step:
        inst.step(0.0, DAY)
    assert step.value.status == "Error"


SIMULATE = """
import sys
import fmpy
for name in sys.argv[2:]:
    try:
        fmpy.simulate_fmu(sys.argv[1], start_values={name: 1e308}, stop_time=10 * 86400.0,
                          output_interval=86400.0)
    except Exception as exc:
        print("RESULT", name, "refused", exc)
    else:
        print("RESULT", name, "ran")
"""


def test_fmpy_simulate_fmu_stops_on_a_parameter_beyond_its_range(plant_fmu_path, tmp_path):
    """fmpy retries a discarded step for as long as fmi2Terminated is false: before the
    ranges this never returned."""
    try:
        r = subprocess.run([sys.executable, "-c", SIMULATE, str(plant_fmu_path), *LOOPED],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("fmpy.simulate_fmu looped for 120 s on a parameter of 1e308")
    results = [line.split()[1:3] for line in r.stdout.splitlines()
               if line.startswith("RESULT ")]
    assert results == [[n, "refused"] for n in LOOPED], (r.stdout, r.stderr[-2000:])
