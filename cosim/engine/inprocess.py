"""The closed loop in plain Python: the same pure classes the FMUs wrap
(:class:`plant_fmu.model.ReservoirModel`, :class:`controller_fmu.law.SampledSuperTwisting`),
on the same samples and in the same order as the FMU master, with no FMI in between.

It is the reference the co-simulation is tested against (equal to 1e-10), the baseline of
the speed benchmark, and the engine of ``cosim convergence``, which needs the nodal
fields the FMUs do not expose. Its rows have the master's columns
(:meth:`cosim.engine.master.Master.columns`).
"""
from __future__ import annotations

import numpy as np

from controller_fmu.configure import build_law
from controller_fmu.law import SampledSuperTwisting, stacked_tracking_errors
from plant_fmu.model import ReservoirModel
from reservoir.regions import N_R_MAX

from .closed_loop import LoopSetup
from ..results.observers import Dispatch
from .spinup import SpinUp


def inprocess_columns(external_names: list[str], setup: LoopSetup | None = None
                      ) -> tuple[list[str], list[str]]:
    """The master's columns and units, from the FMUs' variable tables (no FMU loaded),
    for the geometry of ``setup`` (default: the installed one)."""
    from controller_fmu.table import controller_table
    from plant_fmu.fmu import ReservoirPlant, plant_table
    from reservoir.geometry import load_geometry
    columns, units = ["time"], ["s"]
    ctrl = controller_table(setup.regions if setup else None)
    plant = plant_table(load_geometry(setup.geometry)) if setup else ReservoirPlant.TABLE
    for instance, table in (("plant", plant), ("controller", ctrl)):
        for v in table.rows:
            if v.causality == "output" and v.type == "Real":
                columns.append(f"{instance}.{v.name}")
                units.append(v.unit)
    for name in external_names:
        columns.append(name)
        units.append(ctrl.rows[ctrl.vr(name.split(".", 1)[1])].unit)
    return columns, units


def run_inprocess(setup: LoopSetup, spin: SpinUp, external: np.ndarray, dispatch: Dispatch,
                  on_step=None, on_model=None) -> None:
    """Rows go to ``dispatch``'s observers. ``on_step(k, model, controller)`` is called at
    every t_k, k = 0..n_steps, with the nodal fields the observers' rows do not hold;
    ``on_model(model)`` once, with the plant model."""
    model = ReservoirModel(setup.plant_params, setup.geometry)
    if on_model:
        on_model(model)
    if spin.state is not None:
        model.state = spin.state
    controller = SampledSuperTwisting(build_law(setup.controller_params, setup.regions))
    p = setup.controller_params
    gamma10, R0star = p["gamma10"], p["R0star"]
    law = controller.law
    m_u = model.geometry.n_pressure_regions
    n_r, H, t0 = law.n_r, setup.step, setup.t0
    d0 = m_u + 1  # first demand column of ``external``
    ff = slice(d0 + N_R_MAX, None) if external.shape[1] > d0 + N_R_MAX else None

    def command(y, ext, first=False):
        # y = [y_u, y_R, ...] and ext = [r_u, r_R, D, (Q_ff)]: eq:error on the first m_u + 1
        sigma = stacked_tracking_errors(y[:m_u + 1], ext[:m_u + 1], gamma10, R0star)
        D = ext[d0: d0 + n_r]
        # as the FMU passes it: None when 0 (the same arithmetic, bit for bit)
        Q_ff = ext[ff] if ff is not None and ext[ff].any() else None
        return controller.start(sigma, D, Q_ff) if first else \
            controller.step(H, sigma, D, Q_ff)

    # the row: time, y, then the controller's Q, sigma, nu, demand residual, then external
    n_y, n, m = len(model.output_names()), law.n, law.m
    at = np.cumsum([1, n_y, n, m, m, N_R_MAX])
    y_, Q_, sigma_, nu_, residual_, external_ = (slice(a, b) for a, b in zip(
        at, [*at[1:], at[-1] + external.shape[1]]))
    residual_rows = slice(at[4], at[4] + n_r)

    def record(k, y, out):
        row = dispatch.row()
        row[0] = k * H
        row[y_], row[Q_], row[sigma_], row[nu_] = y, out.Q, controller.sigma, controller.nu
        row[residual_] = 0.0  # unused rows report 0
        row[residual_rows] = law.W @ out.Q - controller.demand
        row[external_] = external[k]
        dispatch.emit(k, t0 + k * H)
        if on_step:
            on_step(k, model, controller)

    y = model.outputs()
    out = command(y, external[0], first=True)
    record(0, y, out)
    jacobi = setup.scenario.ordering == "jacobi"
    for k in range(setup.n_steps):
        if jacobi:
            nxt = command(y, external[k + 1])
        if not model.step(out.Q, H):
            raise FloatingPointError(f"the plant gives non-finite values at step {k + 1}")
        y = model.outputs()
        out = nxt if jacobi else command(y, external[k + 1])
        record(k + 1, y, out)
