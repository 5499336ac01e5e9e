"""Mesh convergence of the closed loop (paper appendix B, fig:convergence), in-process.

For each refinement level the whole scenario (spin-up included) runs on the pure classes,
and two space-time norms are accumulated with the trapezoidal rule over the
communication points:

    ||u||_L2(V,T) = sqrt( int u^T M u dt )        [Pa m s^(1/2)],  M the P1 mass matrix,
    ||sigma||_L2(T) = sqrt( int |sigma(t)|^2 dt )  [Pa s^(1/2)].

The paper's normalised norms divide both by their values on the finest mesh, so they
tend to 1. The table also gives the relative distance to the finest mesh, which is
what converges to 0, and its observed order between successive levels (the plant's
P1 discretisation gives 2 for smooth fields). h̄ is the mean edge length relative to
level 0. The nodal fields are not FMU outputs, so this study uses the in-process loop,
which the tests show equal to the FMU co-simulation to 1e-10.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import closed_loop
from .inprocess import run_inprocess
from .results import Trace
from .run import inprocess_columns
from .scenario import Scenario
from .spinup import spin_up_pure


def _mean_edge(mesh) -> float:
    p, e = mesh.p, mesh.facets  # in 2-D the facets are the edges
    return float(np.mean(np.linalg.norm(p[:, e[0]] - p[:, e[1]], axis=0)))


def run_level(scenario: Scenario, level: int) -> dict:
    s = scenario.with_options(overrides={"plant": {"refinement": float(level)}})
    setup = closed_loop.prepare(s)
    spin = spin_up_pure(setup, baseline=False)
    m_u = spin.outputs_t0.size - 4
    start = closed_loop.start_conditions(setup, spin.outputs_t0[:m_u], spin.outputs_t0[-3])
    external = closed_loop.external_samples(setup, start)
    columns, _ = inprocess_columns(closed_loop.external_inputs(m_u))
    acc = {"u2": [], "s2": []}

    def on_step(k, model, controller):
        u = model.state.u
        acc["u2"].append(float(u @ (model.disc.M @ u)))
        acc["s2"].append(float(controller.sigma @ controller.sigma))

    meshes = []
    run_inprocess(setup, spin, external, Trace(columns), on_step=on_step,
                  on_model=meshes.append)

    def integrate(f):  # trapezoidal rule on the uniform grid
        f = np.asarray(f)
        return float(np.sqrt(setup.step * (f.sum() - 0.5 * (f[0] + f[-1]))))
    mesh = meshes[0].disc.mesh.mesh
    return {"level": level, "elements": int(mesh.t.shape[1]), "edge": _mean_edge(mesh),
            "u": integrate(acc["u2"]), "sigma": integrate(acc["s2"])}


def mesh_convergence(scenario: Scenario, levels: list[int], progress=None) -> str:
    rows = []
    for level in sorted(levels):
        rows.append(run_level(scenario, level))
        if progress:
            r = rows[-1]
            progress(f"level {level}: {r['elements']} elements done")
    fine, h0 = rows[-1], rows[0]["edge"]
    lines = [f"mesh convergence, {scenario.name}, {scenario.n_steps} steps of "
             f"{scenario.step:g} s; normalised by level {fine['level']}",
             f"{'level':>5} {'elements':>8} {'h/h0':>6} {'|u|/|u_f|':>12} {'|s|/|s_f|':>12} "
             f"{'d_u':>10} {'d_sigma':>10} {'order_u':>8} {'order_s':>8}"]
    prev = None
    for r in rows:
        d_u = abs(r["u"] / fine["u"] - 1.0)
        d_s = abs(r["sigma"] / fine["sigma"] - 1.0)
        order = lambda d, p: f"{np.log2(p / d):8.2f}" if p and d else f"{'':8}"
        lines.append(f"{r['level']:5d} {r['elements']:8d} {r['edge'] / h0:6.3f} "
                     f"{r['u'] / fine['u']:12.8f} {r['sigma'] / fine['sigma']:12.8f} "
                     f"{d_u:10.3e} {d_s:10.3e} "
                     f"{order(d_u, prev and prev[0]) if r is not fine else '':>8} "
                     f"{order(d_s, prev and prev[1]) if r is not fine else '':>8}")
        prev = (d_u, d_s)
    return "\n".join(lines)
