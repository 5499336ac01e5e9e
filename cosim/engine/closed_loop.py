"""The plant-controller loop of a scenario, independent of how it is stepped: parameters
of both FMUs, the wiring, the communication grid and the external signals.

The FMU master (:mod:`cosim.engine.simulation`) and the in-process loop
(:mod:`cosim.engine.inprocess`) both start from :func:`prepare`, so they run the same law
on the same samples.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from controller_fmu.configure import build_law, default_parameters
from controller_fmu.nominal import nominal_B0
from controller_fmu.weights import optimise_weights
from reservoir.geometry import DEFAULT_GEOMETRY, load_geometry
from reservoir.parameters import PlantParameters
from reservoir.production import ProductionHistory, load_production
from reservoir.regions import N_R_MAX, output_regions

from ..scenarios import signals
from .connections import Connection
from .foreign import ours
from ..scenarios.scenario import Scenario, ScenarioError


@dataclass(frozen=True)
class LoopSetup:
    scenario: Scenario
    plant_params: PlantParameters
    #: plant FMU parameters set by the master (the scenario's overrides)
    plant_overrides: dict
    #: controller FMU parameters set by the master (demand rows, W, the scenario's overrides)
    controller_overrides: dict
    #: every controller parameter: defaults updated with the overrides
    controller_params: dict
    W: np.ndarray  # (n_r, n)
    production: ProductionHistory
    t0: float  # s on the FMUs' clock
    step: float
    n_steps: int
    #: the output regions of the scenario's geometry
    regions: object = None
    #: the scenario's geometry file (the installed one unless the scenario names another)
    geometry: str = str(DEFAULT_GEOMETRY)

    @property
    def n_r(self) -> int:
        return self.W.shape[0]

    @property
    def t_end(self) -> float:
        return self.t0 + self.n_steps * self.step

    @property
    def t_rel(self) -> np.ndarray:
        return self.step * np.arange(self.n_steps + 1)


def geometry_file(scenario: Scenario) -> str:
    """The scenario's geometry file (the installed one unless it names another)."""
    return str(scenario.geometry or DEFAULT_GEOMETRY)


def check_no_controller(scenario: Scenario) -> None:
    """A scenario that runs the plant alone refuses controller parameters: they would
    change nothing, silently."""
    if scenario.controller:
        name = sorted(scenario.controller)[0]
        raise ScenarioError(f"{scenario.origin('controller.' + name)}: a {scenario.kind} "
                            f"scenario runs the plant alone, without a controller")


def not_a_parameter(name: str, known, fmu: str) -> str:
    """Why ``name`` is refused: an array given as one value (``K1`` for K1[1..6]), or a
    name the FMU does not have, with the closest it has."""
    import difflib
    elements = [k for k in known if k.startswith(name + "[")]
    if elements:
        return (f"{name} is an array of {len(elements)} values ({elements[0]} .. "
                f"{elements[-1]}): give all {len(elements)}, {fmu}.{name}=V1,V2,..., or "
                f"one element, {fmu}.{name}[i]=VALUE")
    close = difflib.get_close_matches(name, list(known), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"not a parameter of the {fmu} FMU{hint}"


def expand_arrays(scenario: Scenario, section: str, known) -> Scenario:
    """The scenario with each array value of ``section`` (a tuple: ``K1 = [...]`` in the
    file, ``--set controller.K1=a,b,...``) set element by element, ``K1[1]`` ... in the
    order of ``known`` (the FMU's table), where it was given (for the errors)."""
    values = getattr(scenario, section)
    if not any(isinstance(v, tuple) for v in values.values()):
        return scenario
    out, marks = {}, dict(scenario.overridden)
    for name, value in values.items():
        if not isinstance(value, tuple):
            out[name] = value
            continue
        where = scenario.origin(f"{section}.{name}")
        elements = [k for k in known if k.startswith(name + "[")]
        if not elements and not ours(scenario, section):
            raise ScenarioError(f"{where}: a list is set element by element on our FMUs "
                                f"only; give {section}.{name}[1], ... for this one")
        if not elements:
            raise ScenarioError(f"{where}: {section}.{name} takes one number, not a list")
        if len(value) != len(elements):
            raise ScenarioError(f"{where}: {name} has {len(elements)} elements "
                                f"({elements[0]} .. {elements[-1]}); got {len(value)} values")
        out.update(zip(elements, value))
        if f"{section}.{name}" in marks:
            origin = marks.pop(f"{section}.{name}")
            marks.update({f"{section}.{e}": origin for e in elements})
    return dataclasses.replace(scenario, **{section: out}, overridden=tuple(marks.items()))


def prepare(scenario: Scenario) -> LoopSetup:
    """The loop's set-up, every parameter checked. A plant or controller FMU that is not
    ours (:mod:`cosim.engine.foreign`) gets the scenario's values as they are, checked by that
    FMU; a plant not ours also takes the sigmoid references to the mean of its initial
    pressures instead of the mass balance, which needs our plant's storage."""
    check_geometry(scenario)
    regions = output_regions(geometry_file(scenario))
    known = [f.name for f in fields(PlantParameters)]
    params = default_parameters(regions)
    our_plant, our_controller = ours(scenario, "plant"), ours(scenario, "controller")
    scenario = expand_arrays(expand_arrays(scenario, "plant", known if our_plant else ()),
                             "controller", params if our_controller else ())
    plant_params = _plant_parameters(scenario, known) if our_plant else PlantParameters()
    if not our_plant and scenario.pressure.target == "mass-balance":
        scenario = dataclasses.replace(scenario, pressure=dataclasses.replace(
            scenario.pressure, target="initial-mean"))
    if our_controller:
        unknown = sorted(set(scenario.controller) - set(params))
        if unknown:
            raise ScenarioError(f"{scenario.origin('controller.' + unknown[0])}: "
                                f"{not_a_parameter(unknown[0], params, 'controller')}")
        params.update(scenario.controller)
    W = weights(scenario, params, regions)
    if our_controller:
        overrides = {"n_demand": float(len(scenario.demand))}
        overrides.update({f"W[{r + 1},{j + 1}]": float(W[r, j])
                          for r in range(W.shape[0]) for j in range(W.shape[1])})
        overrides.update(scenario.controller)
        params.update(overrides)
        try:
            build_law(params, regions)  # fail here with the reason, before any FMU loads
        except ValueError as exc:
            set_here = [k for k, _ in scenario.overridden if k.startswith("controller.")]
            where = ", ".join(scenario.origin(k) for k in set_here) or scenario.source
            raise ScenarioError(f"{where}: the controller cannot be built: {exc}") from None
    else:  # only what the user gives it: our gains and W would be refused, or worse
        overrides = dict(scenario.controller)
    _check_ranges(scenario)
    production = load_production(scenario.production) if scenario.production \
        else load_production()
    return LoopSetup(scenario, plant_params, dict(scenario.plant), overrides, params, W,
                     production, scenario.start, scenario.step, scenario.n_steps, regions,
                     geometry_file(scenario))


def _plant_parameters(scenario: Scenario, known) -> PlantParameters:
    unknown = sorted(set(scenario.plant) - set(known))
    if unknown:
        close = not_a_parameter(unknown[0], known, "plant")
        raise ScenarioError(f"{scenario.origin('plant.' + unknown[0])}: {close} (known: "
                            f"{', '.join(known)})")
    try:
        return PlantParameters(**_plant_kwargs(scenario.plant))
    except (TypeError, ValueError) as exc:
        # PlantParameters names the field first: "diffusivity must be positive, ..."
        name = str(exc).split()[0]
        where = scenario.origin(f"plant.{name}") if name in scenario.plant else \
            f"{scenario.source}: plant"
        raise ScenarioError(f"{where}: {exc}") from None


def _check_ranges(scenario: Scenario) -> None:
    """The scenario's and --set's values within the ranges the FMUs declare, refused here
    naming where they were given: the FMU refuses them too, but at its initialisation,
    naming only the parameter (and the in-process engine loads no FMU)."""
    from controller_fmu.table import RANGES as CONTROLLER
    from plant_fmu.fmu import RANGES as PLANT
    for section, ranges in (("plant", PLANT), ("controller", CONTROLLER)):
        if not ours(scenario, section):
            continue  # that FMU declares its own ranges
        for name, value in getattr(scenario, section).items():
            r = ranges.get(name.split("[")[0])  # W[1,2]: W's range
            if r and not r["min"] <= value <= r["max"]:
                raise ScenarioError(f"{scenario.origin(section + '.' + name)}: {value!r} is "
                                    f"outside the FMU's range [{r['min']!r}, {r['max']!r}]")


def check_geometry(scenario: Scenario) -> None:
    """The scenario's geometry file must be valid (a GeometryError names the file and the
    entry). Its FMUs are built for it (:func:`cosim.engine.fmus.geometry_dir`)."""
    if scenario.geometry is not None:
        try:
            load_geometry(scenario.geometry)
        except ValueError as exc:
            raise ScenarioError(f"{scenario.source}: geometry: {exc}") from None


def _plant_kwargs(overrides: dict) -> dict:
    kwargs = dict(overrides)
    if "refinement" in kwargs and float(kwargs["refinement"]).is_integer():
        kwargs["refinement"] = int(kwargs["refinement"])
    return kwargs


def weights(scenario: Scenario, params: dict, regions) -> np.ndarray:
    """W (n_r, n): the scenario's rows, ones or optimised on each row's wells."""
    n = regions.n
    pattern = np.zeros((len(scenario.demand), n))
    for r, row in enumerate(scenario.demand):
        bad = [j + 1 for j in row.wells if not 0 <= j < n]
        if bad:
            raise ScenarioError(f"{scenario.source}: demand[{r + 1}].wells: well {bad[0]} does "
                                f"not exist (the geometry has {n})")
        pattern[r, list(row.wells) or slice(None)] = 1.0
    if scenario.weights == "given":
        W = np.array(scenario.weight_values, float)
        if W.shape != pattern.shape:
            raise ScenarioError(f"{scenario.source}: weights.values: expected {pattern.shape[0]}"
                                f" rows of {n} numbers, got shape {W.shape}")
        return W
    if scenario.weights == "ones" or not len(pattern):
        return pattern
    incidence = np.array([[params[f"B0_incidence[{i + 1},{j + 1}]"] for j in range(n)]
                          for i in range(regions.m)])
    B0 = nominal_B0(regions, params["beta0"], params["thickness"], incidence)
    return optimise_weights(B0, pattern).W.copy()


# ----- wiring --------------------------------------------------------------------------------

def connections(m_u: int, n_wells: int) -> list[Connection]:
    """Plant outputs to the controller's measurements, the controller's Q to the plant."""
    c = [Connection(f"plant.y_u[{i + 1}]", f"controller.y_u[{i + 1}]") for i in range(m_u)]
    c.append(Connection("plant.y_R[1]", "controller.y_R[1]"))
    c += [Connection(f"controller.Q[{j + 1}]", f"plant.Q[{j + 1}]") for j in range(n_wells)]
    return c


def external_inputs(m_u: int, n_feedforward: int = 0) -> list[str]:
    """The controller inputs fed by the scenario, in the order of :func:`external_samples`;
    ``n_feedforward``: the wells of a scenario with a feedforward schedule (else 0)."""
    return [f"controller.r_u[{i + 1}]" for i in range(m_u)] + ["controller.r_R[1]"] \
        + [f"controller.D[{r + 1}]" for r in range(N_R_MAX)] \
        + [f"controller.Q_ff[{j + 1}]" for j in range(n_feedforward)]


def feedforward_wells(setup: LoopSetup) -> int:
    """The Q_ff inputs the scenario feeds: every well with a schedule, else none."""
    return setup.regions.n if setup.scenario.feedforward.on else 0


def start_conditions(setup: LoopSetup, y_u0: np.ndarray, u_mean0: float) -> signals.StartConditions:
    p = setup.plant_params
    area = float(setup.regions.total_area)
    return signals.StartConditions(np.asarray(y_u0, float), float(u_mean0),
                                   p.compressibility * p.thickness * area, p.background_rate)


def reference_demand_volume(setup: LoopSetup) -> float:
    """int_t0^t0+T sum_r D_r dt [m^3] over the pressure reference's duration T, on the
    grid of steps (what the ``mass-balance`` target needs)."""
    s = setup.scenario
    if not s.demand:
        return 0.0
    n = int(np.ceil(s.pressure.duration / setup.step - 1e-9))
    return signals.demand_volume(s.demand, setup.production, setup.t0, setup.step, n)


def external_samples(setup: LoopSetup, start: signals.StartConditions,
                     schedule=None) -> np.ndarray:
    """(n_steps + 1, m_u + 1 + N_R_MAX [+ n]): r_u, r_R, D (unused rows 0) and, with a
    feedforward ``schedule`` (:class:`cosim.engine.feedforward.Schedule`), Q_ff at every t_k."""
    s, t_rel = setup.scenario, setup.t_rel
    D = signals.demand(s.demand, setup.production, setup.t0 + t_rel, setup.step)
    r_u = schedule.y_u if s.pressure.profile == "feedforward" else signals.pressure_references(
        s.pressure, t_rel, start, reference_demand_volume(setup), D.sum(axis=1), setup.step)
    r_R = schedule.y_R if s.seismicity.profile == "feedforward" else \
        signals.seismicity_reference(s.seismicity, t_rel, start)
    m_u = start.y_u.size
    n_ff = feedforward_wells(setup)
    out = np.zeros((t_rel.size, m_u + 1 + N_R_MAX + n_ff))
    out[:, :m_u] = r_u
    out[:, m_u] = r_R
    out[:, m_u + 1: m_u + 1 + D.shape[1]] = D
    if n_ff:
        out[:, m_u + 1 + N_R_MAX:] = schedule.at_samples()
    return out
