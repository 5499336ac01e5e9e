"""``cosim ssp``: the closed loop of a scenario as an SSP 1.0 package, for hosts that run
SSPs (ecos, and any SSP-aware tool).

The archive holds ``SystemStructure.ssd`` and, in ``resources/``, three FMUs:
  * ``ReservoirPlant.fmu`` with ``resources/initial_state.bin``: the plant state at the
    scenario's start after the spin-up, serialised by our master (hosts cannot restore
    an FMU state from a file, so the plant reads it at initialization);
  * ``SuperTwistingController.fmu``;
  * ``ScenarioSignals.fmu`` with ``resources/signals.csv``: the references and demand.
The ssd declares every connector, the wiring of :func:`cosim.engine.closed_loop.connections`
plus signals -> controller, one parameter set ``initialValues`` with the scenario's
parameter values (W, n_demand, overrides), and the experiment. Its clock is the time
since the scenario's start (0 to n H), as in ``results.csv``; the plant's state from the
spin-up carries no clock of its own into the SSP.

Timing. SSP hosts such as ecos step every FMU on the values of the previous
communication point (Jacobi). Our controller takes its inputs as the samples at the end
of its step, so the signal table leads the grid by one step: at t_k the signals FMU
outputs the samples of t_k+1, exactly what our master's Jacobi ordering feeds. An ecos run
then reproduces ``cosim run --ordering jacobi``. In initialization mode the signals FMU
outputs the samples of t0, so a host's initial exchange gives the controller what our
master gives it, and Q(t0) is the same.
"""
from __future__ import annotations

import io
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

import fmpy
import numpy as np

from plant_fmu.fmu import INITIAL_STATE_FILE
from signals_fmu.fmu import TABLE_FILE, signal_names

from . import closed_loop
from .fmus import CLOSED_LOOP, locate_fmus
from ..scenarios.scenario import Scenario
from .spinup import spin_up_fmu
from ..scenarios.start_values import SSV, ssv_parameter

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": SSV}
PARAMETER_SET = "initialValues"


def _with_resource(fmu: Path, name: str, data: bytes, out: Path) -> Path:
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename != f"resources/{name}":
                dst.writestr(item, src.read(item.filename))
        dst.writestr(f"resources/{name}", data)
    return out


def _connectors(parent, fmu: Path):
    md = fmpy.read_model_description(str(fmu))
    node = SubElement(parent, "ssd:Connectors")
    for v in md.modelVariables:
        if v.causality in ("input", "output", "parameter"):
            c = SubElement(node, "ssd:Connector", {"name": v.name, "kind": v.causality})
            SubElement(c, f"ssc:{v.type}", {"unit": v.unit} if v.unit else {})
    return {v.name: v for v in md.modelVariables}


def _parameters(component, values: dict, variables):
    if not values:
        return
    bindings = SubElement(component, "ssd:ParameterBindings")
    binding = SubElement(bindings, "ssd:ParameterBinding")
    holder = SubElement(binding, "ssd:ParameterValues")
    pset = SubElement(holder, "ssv:ParameterSet", {"version": "1.0", "name": PARAMETER_SET})
    params = SubElement(pset, "ssv:Parameters")
    for name, value in values.items():
        ssv_parameter(params, name, variables[name].type, value)


def start_values(scenario: Scenario, fmu_dir: Path, build: bool = True) -> dict[str, dict]:
    """Every parameter of the plant and the controller as the scenario runs them: each
    FMU's declared start, replaced by the scenario's values (its demand's W and n_demand,
    its [plant] and [controller] tables and overrides). Written as an SSV
    (``cosim ssp --ssv``), it is a file ``--start-values`` reads back: the same run."""
    setup = closed_loop.prepare(scenario)
    fmus = locate_fmus(fmu_dir, build, CLOSED_LOOP, geometry=scenario.geometry)
    values = {}
    for section, fmu, given in zip(("plant", "controller"), fmus,
                                   (setup.plant_overrides, setup.controller_overrides)):
        values[section] = {
            v.name: given.get(v.name, int(v.start) if v.type == "Integer" else float(v.start))
            for v in fmpy.read_model_description(str(fmu)).modelVariables
            if v.causality == "parameter" and v.type in ("Real", "Integer")}
    return values


def write_ssp(scenario: Scenario, out: Path, fmu_dir: Path, build: bool = True) -> dict:
    """Write the SSP; returns the experiment (start, stop, step) for running it."""
    setup = closed_loop.prepare(scenario)
    # a scenario's own geometry has its own plant and controller; the signals FMU has
    # none, only the sizes of its table
    plant_fmu, controller_fmu = locate_fmus(fmu_dir, build, CLOSED_LOOP,
                                            geometry=scenario.geometry)
    (signals_fmu,) = locate_fmus(fmu_dir, build, ("ScenarioSignals",))
    m_u, n = setup.regions.m - 1, setup.regions.n
    carried = {v.name for v in fmpy.read_model_description(str(signals_fmu)).modelVariables}
    missing = [v for v in signal_names(m_u, n) if v not in carried]
    if missing:  # before the spin-up
        raise ValueError(f"{scenario.name}: its geometry has {m_u} towns and {n} wells, but "
                         f"the signals FMU is sized for the installed geometry (no "
                         f"{missing[0]}); no SSP for this geometry")
    spin = spin_up_fmu(plant_fmu, setup, baseline=False)
    start = closed_loop.start_conditions(setup, spin.y_u0(), spin.outputs_t0["u_mean"])
    schedule = None
    if scenario.feedforward.on:
        from .feedforward import schedule_of
        schedule = schedule_of(scenario)
    external = closed_loop.external_samples(setup, start, schedule)
    if not closed_loop.feedforward_wells(setup):  # the table always has Q_ff: here 0
        external = np.hstack([external, np.zeros((len(external), n))])
    # the first row (initialization) holds the samples of t0; then the row at t_k those of
    # t_k+1 (module docstring). The SSP's clock starts at the scenario's start.
    times = np.concatenate([[-setup.step], setup.t_rel])
    lead = np.vstack([external[:1], external[1:], external[-1:]])
    table = io.StringIO()
    table.write(",".join(["time"] + signal_names(m_u, n)) + "\n")
    np.savetxt(table, np.column_stack([times, lead]), delimiter=",", fmt="%.17g")
    root = Element("ssd:SystemStructureDescription",
                   {**{f"xmlns:{k}": v for k, v in NS.items()}, "version": "1.0",
                    "name": scenario.name})
    system = SubElement(root, "ssd:System", {"name": "closed-loop"})
    elements = SubElement(system, "ssd:Elements")
    with tempfile.TemporaryDirectory(prefix="ssp_") as tmp:
        tmp = Path(tmp)
        state = spin.state or b""
        fmus = {
            "plant": (_with_resource(plant_fmu, INITIAL_STATE_FILE, state,
                                     tmp / plant_fmu.name) if state else plant_fmu,
                      setup.plant_overrides),
            "controller": (controller_fmu, setup.controller_overrides),
            "signals": (_with_resource(signals_fmu, TABLE_FILE, table.getvalue().encode(),
                                       tmp / signals_fmu.name), {}),
        }
        for name, (path, values) in fmus.items():
            component = SubElement(elements, "ssd:Component",
                                   {"name": name, "source": f"resources/{path.name}",
                                    "type": "application/x-fmu-sharedlibrary"})
            _parameters(component, values, _connectors(component, path))
        wiring = closed_loop.connections(m_u, n) + [
            closed_loop.Connection(f"signals.{v}", f"controller.{v}")
            for v in signal_names(m_u, n)]
        node = SubElement(system, "ssd:Connections")
        for c in wiring:
            (se, sc), (ee, ec) = (x.split(".", 1) for x in (c.source, c.target))
            SubElement(node, "ssd:Connection", {"startElement": se, "startConnector": sc,
                                                "endElement": ee, "endConnector": ec})
        SubElement(root, "ssd:DefaultExperiment", {"startTime": "0.0",
                                                   "stopTime": repr(setup.n_steps * setup.step)})
        indent(root)
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", b'<?xml version="1.0" encoding="UTF-8"?>\n'
                       + tostring(root, encoding="utf-8"))
            for path, _ in fmus.values():
                z.write(path, f"resources/{path.name}")
        shutil.move(partial, out)
    return {"start": 0.0, "stop": setup.n_steps * setup.step, "step": setup.step,
            "steps": setup.n_steps}
