"""Sampled co-simulation through the FMUs against a monolithic scipy ``solve_ivp`` BDF of
the same closed loop, "as the paper ran it" (appendix B), at equal accuracy.

The monolithic model is the continuous-time loop: the P1 plant as an ODE system
(M u' = -c K u + F Q / (beta h), R' = R(-gamma1 u' - gamma2 (R - R*)), events' = R_mean),
the law evaluated continuously (Q = law(sigma(t), nu, D(t)), nu' = -K2 ⌈sigma⌋^a2), the
same spin-up state, references and demand (here sampled at t, not averaged over a step).
Accuracy is measured against a fine-H reference: the sampled loop at H = ``--ref-step``
(in-process, equal to the FMU loop to 1e-10). Errors are taken on the daily grid:

    e_u = max_t,i |y_u,i - y_u,i^ref| [MPa],   e_N = |events(T) - events^ref(T)|.

    python benchmarks/monolithic_bdf.py [--years 2] [--ref-step 1h] [--rtol 1e-3 1e-5] [--budget 600]

Every figure comes from this one run on this machine.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.sparse.linalg import splu

from controller_fmu.configure import build_law
from controller_fmu.law import tracking_errors
from cosim.engine import closed_loop
from cosim.scenarios import signals
from cosim.scenarios.durations import parse_duration
from cosim.engine.simulation import simulate
from cosim.scenarios.reader import load_scenario
from cosim.engine.spinup import spin_up_pure
from plant_fmu.model import ReservoirModel
from reservoir.production import RESERVOIR_M3_PER_SURFACE_M3

DAY = 86400.0


class OverBudget(RuntimeError):
    """The BDF run passed its wall-time budget; ``t`` is how far it got [s after t0]."""

    def __init__(self, t: float, wall: float):
        super().__init__(f"stopped after {wall:.0f} s at {t / 365.25 / DAY:.2f} yr")
        self.t, self.wall = t, wall


def monolithic(setup, spin, rtol: float, atol_scale: float = 1e-6, budget: float = 600.0):
    """solve_ivp BDF of the continuous loop from t0 over the scenario's duration; returns
    (daily times, y_u on them (n, m_u), events at the end, wall time, nfev). Raises
    :class:`OverBudget` once it has run ``budget`` seconds: the discontinuous law makes
    BDF take tiny steps, and a benchmark must end."""
    model = ReservoirModel(setup.plant_params)
    d, p = model.disc, setup.plant_params
    law = build_law(setup.controller_params)
    gamma10, R0star = setup.controller_params["gamma10"], setup.controller_params["R0star"]
    m_u = d.region_weights.shape[0] - 1
    N = d.n_nodes
    M_lu = splu(d.M.tocsc())
    cK = p.diffusivity * d.K
    source = d.F / (p.compressibility * p.thickness)
    start = closed_loop.start_conditions(setup, spin.y_u0(), spin.outputs_t0["u_mean"])
    s = setup.scenario
    target = signals.pressure_target(s.pressure, start, closed_loop.reference_demand_volume(setup))
    f = setup.production

    def rates(t, x):
        if time.perf_counter() - wall > budget:
            raise OverBudget(t - setup.t0, time.perf_counter() - wall)
        u, R, nu = x[:N], x[N:2 * N], x[2 * N:2 * N + law.m]
        tau = t - setup.t0
        r_u = start.y_u + (target - start.y_u) * signals.sigmoid(tau, s.pressure.duration,
                                                                   s.pressure.steepness)
        D = np.array([row.scale * f.surface_rate(t) * RESERVOIR_M3_PER_SURFACE_M3
                      for row in s.demand])
        sigma = tracking_errors(d.region_weights[:m_u] @ u, d.region_weights[-1] @ R, r_u,
                                start.background_rate, gamma10, R0star)
        Q = law.unconstrained(sigma, nu, D)
        u_t = M_lu.solve(-(cK @ u) + source @ Q)
        R_t = R * (-model.gamma1 * u_t - p.gamma2 * (R - p.background_rate))
        return np.concatenate([u_t, R_t, law.nu_rate(sigma), [d.mean_weights @ R]])

    state = spin.state
    x0 = np.concatenate([state.u, state.R, np.zeros(law.m), [0.0]])
    atol = np.concatenate([np.full(N, atol_scale * 1e6), np.full(N, atol_scale * 1e-8),
                           np.full(law.m, atol_scale * 1e-3), [atol_scale]])
    t_end = setup.t_end
    days = setup.t0 + DAY * np.arange(int((t_end - setup.t0) / DAY) + 1)
    wall = time.perf_counter()
    sol = solve_ivp(rates, (setup.t0, t_end), x0, method="BDF", rtol=rtol, atol=atol,
                    t_eval=days)
    wall = time.perf_counter() - wall
    if not sol.success:
        raise RuntimeError(f"failed at {(sol.t[-1] - setup.t0) / 365.25 / DAY:.2f} yr after "
                           f"{wall:.1f} s: {sol.message}")
    y_u = (d.region_weights[:m_u] @ sol.y[:N]).T
    return days - setup.t0, y_u, sol.y[-1, -1], wall, sol.nfev


def sampled(scenario, step, engine, fmu_dir):
    """Run the sampled loop, return (times since t0, y_u rows, events at the end, wall)."""
    r = simulate(scenario, step=step, fmus=fmu_dir, engine=engine)
    y_u = r.table.columns([f"plant.y_u[{i + 1}]" for i in range(5)])
    return r.time, y_u, r.summary["events"], r.summary["wall_time_loop_s"]


def on_days(t, y, days):
    return np.column_stack([np.interp(days, t, y[:, i]) for i in range(y.shape[1])])


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--years", type=float, default=2.0)
    a.add_argument("--ref-step", default="1h")
    a.add_argument("--rtol", type=float, nargs="+", default=[1e-3, 1e-5])
    a.add_argument("--fmus", type=Path, default=Path("fmus"))
    a.add_argument("--budget", type=float, default=600.0,
                   help="wall seconds allowed to each BDF run (default 600)")
    args = a.parse_args(argv)
    s = load_scenario("scenario-1")
    s = s.with_options(duration=round(args.years * 365.25) * DAY)
    setup = closed_loop.prepare(s)
    spin = spin_up_pure(setup, baseline=False)
    t_ref, y_ref, n_ref, w_ref = sampled(s, parse_duration(args.ref_step), "inprocess", args.fmus)
    days = DAY * np.arange(int(s.duration / DAY) + 1)
    y_ref_days = on_days(t_ref, y_ref, days)
    print(f"scenario-1 over {args.years:g} years from Dec 1991; reference: sampled loop at "
          f"H = {args.ref_step} ({w_ref:.1f} s)")
    print(f"{'method':34s} {'wall [s]':>9} {'e_u [MPa]':>10} {'e_events':>9}")
    rows = {}
    for engine in ("fmu", "inprocess"):
        t, y, n, wall = sampled(s, DAY, engine, args.fmus)
        e_u = np.abs(on_days(t, y, days) - y_ref_days).max() / 1e6
        rows[engine] = (wall, e_u)
        print(f"{'sampled H = 1 d, ' + engine:34s} {wall:9.3f} {e_u:10.4f} {abs(n - n_ref):9.4f}",
              flush=True)
    for rtol in args.rtol:
        try:
            t, y, n, wall, nfev = monolithic(setup, spin, rtol, budget=args.budget)
        except OverBudget as exc:
            years = s.duration / 365.25 / DAY
            print(f"{f'monolithic BDF rtol {rtol:g}':34s} {exc} of {years:g}: at least "
                  f"{exc.wall / rows['fmu'][0]:.0f}x the FMU loop's time for the whole run "
                  f"(a lower bound; its accuracy is not known)", flush=True)
            continue
        except RuntimeError as exc:
            print(f"{f'monolithic BDF rtol {rtol:g}':34s} {exc}", flush=True)
            continue
        e_u = np.abs(y - y_ref_days).max() / 1e6
        rows[f"bdf {rtol:g}"] = (wall, e_u)
        print(f"{f'monolithic BDF rtol {rtol:g}':34s} {wall:9.3f} {e_u:10.4f} "
              f"{abs(n - n_ref):9.4f}   ({nfev} rate evaluations)", flush=True)
    fmu_wall, fmu_err = rows["fmu"]
    equal = [(w, k) for k, (w, e) in rows.items() if k.startswith("bdf") and e <= fmu_err]
    if equal:
        w, k = min(equal)
        print(f"FMU co-simulation is {w / fmu_wall:.1f}x faster than the cheapest {k} with "
              f"equal or better accuracy")
    elif not any(k.startswith("bdf") for k in rows):
        print("no BDF run finished (see above): the speed-up is the lower bound printed, "
              "and the accuracies were not compared")
    else:
        print("no BDF tolerance tried reached the FMU loop's accuracy; lower --rtol")


if __name__ == "__main__":
    main()
