"""Mesh convergence of the closed loop (paper appendix B, fig:convergence), in-process.

For each refinement level the whole scenario (spin-up included) runs on the pure classes,
and two space-time norms are accumulated with the trapezoidal rule over the
communication points:

    ||u||_L2(V,T) = sqrt( int u^T M u dt )        [Pa m s^(1/2)],  M the P1 mass matrix,
    ||sigma||_L2(T) = sqrt( int |sigma(t)|^2 dt )  [Pa s^(1/2)].

The paper's normalised norms divide both by their values on the finest mesh, so they
tend to 1. A ratio of norms can cross 1, so the table also gives a distance that must
go to 0: d_y = max over time and regions of |y_u - y_u^finest| [MPa], with its observed
order between successive levels. h/h0 is the mean edge length relative to level 0. The nodal fields are not FMU outputs, so this study uses the in-process loop,
which the tests show equal to the FMU co-simulation to 1e-10.
"""
from __future__ import annotations

import numpy as np

from ..engine import closed_loop
from ..forked import in_child
from ..engine.inprocess import inprocess_columns, run_inprocess
from ..results.observers import Dispatch, RunInfo
from ..scenarios.scenario import Scenario
from ..engine.spinup import spin_up_pure


def _mean_edge(mesh) -> float:
    p, e = mesh.p, mesh.facets  # in 2-D the facets are the edges
    return float(np.mean(np.linalg.norm(p[:, e[0]] - p[:, e[1]], axis=0)))


def run_level(scenario: Scenario, level: int) -> dict:
    s = scenario.with_options(overrides={"plant": {"refinement": float(level)}})
    setup = closed_loop.prepare(s)
    spin = spin_up_pure(setup, baseline=False)
    y_u0 = spin.y_u0()
    start = closed_loop.start_conditions(setup, y_u0, spin.outputs_t0["u_mean"])
    external = closed_loop.external_samples(setup, start)
    columns, units = inprocess_columns(closed_loop.external_inputs(y_u0.size))
    acc = {"u2": [], "s2": [], "y_u": []}

    def on_step(k, model, controller):
        u = model.state.u
        acc["u2"].append(float(u @ (model.disc.M @ u)))
        acc["s2"].append(float(controller.sigma @ controller.sigma))
        acc["y_u"].append(model.region_pressures())

    meshes = []
    no_observers = Dispatch([], RunInfo(columns, units, setup.t0, setup.n_steps, setup.step))
    run_inprocess(setup, spin, external, no_observers, on_step=on_step, on_model=meshes.append)

    def integrate(f):  # trapezoidal rule on the uniform grid
        f = np.asarray(f)
        return float(np.sqrt(setup.step * (f.sum() - 0.5 * (f[0] + f[-1]))))
    mesh = meshes[0].disc.mesh.mesh
    return {"level": level, "elements": int(mesh.t.shape[1]), "edge": _mean_edge(mesh),
            "u": integrate(acc["u2"]), "sigma": integrate(acc["s2"]),
            "y_u": np.array(acc["y_u"])}


def mesh_convergence(scenario: Scenario, levels: list[int], progress=None):
    """(rows, printable table); rows as returned by :func:`run_level`."""
    rows = []
    for level in sorted(levels):
        # each level in a child that a signal ends at once: a fine level's factorisation
        # is one native call of a minute, which held Ctrl-C until it returned
        rows.append(in_child(lambda: run_level(scenario, level)))
        if progress:
            r = rows[-1]
            progress(f"level {level}: {r['elements']} elements done")
    fine, h0 = rows[-1], rows[0]["edge"]
    lines = [f"mesh convergence, {scenario.name}, {scenario.n_steps} steps of "
             f"{scenario.step:g} s; normalised by level {fine['level']}",
             f"{'level':>5} {'elements':>8} {'h/h0':>6} {'|u|/|u_f|':>12} {'|s|/|s_f|':>12} "
             f"{'d_y [MPa]':>10} {'order':>6}"]
    prev = None
    for r in rows:
        d_y = float(np.abs(r["y_u"] - fine["y_u"]).max()) / 1e6
        order = f"{np.log2(prev / d_y):6.2f}" if prev and d_y and r is not fine else ""
        lines.append(f"{r['level']:5d} {r['elements']:8d} {r['edge'] / h0:6.3f} "
                     f"{r['u'] / fine['u']:12.8f} {r['sigma'] / fine['sigma']:12.8f} "
                     f"{d_y:10.3e} {order:>6}")
        prev = d_y
    return rows, "\n".join(lines)
