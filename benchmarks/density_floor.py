"""How the certified lower bound on the events of scenario-1-feasible depends on the floor
of the event density d(x) = floor + (1 - floor) exp(-|x - c|^2 / (2 width^2)).

    OPENBLAS_NUM_THREADS=1 python benchmarks/density_floor.py [--floors 0.05,0.02,0.01,1e-4]
        [--budget 120]

For each floor the density width is re-calibrated (plant_fmu.calibration.calibrate_width,
its default bracket 1..10 km) so that the uncontrolled history gives the observed 712
events, Dec 1991 - Jan 2023; then the bounds of cosim/optimal/bound.py are computed on the
scenario's plant with that d(x): demand_bound (every schedule that meets the demand) and
pressure_bound (also 0 <= u <= 35 MPa, ``--budget`` seconds each). The pressure and the
spun-up state do not depend on d(x), only gamma_1 = gamma_1^M d(x) does. The geometry loader
needs floor > 0, so 1e-4 stands for floor -> 0.

The scenario's geometry (groningen-core.toml) defines its seismicity region as d(x) >= 0.5;
with another floor or width that set moves, and at some widths the mesh check refuses it (a
well's support triangle across the region boundary). Neither the bounds nor the history's
count depend on the regions, so the region is held at the shipped one: the circle where the
shipped d(x) >= 0.5 (checked: the same region weights on the mesh). Prints the machine, the
date and the commit first, then a markdown table.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.scenarios import signals  # noqa: E402
from cosim.engine.closed_loop import prepare  # noqa: E402
from cosim.optimal.bound import demand_bound, pressure_bound  # noqa: E402
from cosim.optimal.problem import problem_for  # noqa: E402
from cosim.scenarios.reader import load_scenario  # noqa: E402
from cosim.engine.spinup import spin_up_pure  # noqa: E402
from plant_fmu.calibration import calibrate_width, events_for_width  # noqa: E402
from plant_fmu.model import ReservoirModel  # noqa: E402
from reservoir.geometry import Region, load_geometry  # noqa: E402
from reservoir.parameters import PlantParameters  # noqa: E402


def fixed_region(g):
    """``g`` with its seismicity region {d >= d0} replaced by the same set as a circle."""
    d = g.density
    a = (g.seismicity_density_at_least - d.floor) / (1.0 - d.floor)
    radius = d.width_km * np.sqrt(-2.0 * np.log(a))
    return dataclasses.replace(g, seismicity_density_at_least=None, seismicity_region=Region(
        g.seismicity_region_name, center=d.center, radius=radius)), radius


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floors", default="0.05,0.02,0.01,1e-4", help="comma list, each > 0")
    ap.add_argument("--budget", type=float, default=120.0, help="seconds a pressure bound")
    args = ap.parse_args()
    floors = [float(f) for f in args.floors.split(",")]
    here = Path(__file__).parent
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=here).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True,
                           cwd=here).stdout.strip()
    print(f"# benchmarks/density_floor.py, scenario-1-feasible, {platform.node()}, "
          f"{datetime.datetime.now():%Y-%m-%d %H:%M}, commit {commit}"
          f"{' (with uncommitted changes)' if dirty else ''}, budget {args.budget:g} s a "
          f"pressure bound", flush=True)
    wall0 = time.perf_counter()
    s = load_scenario("scenario-1-feasible")
    setup = prepare(s)
    if setup.plant_params != PlantParameters():  # calibrate_width uses the defaults
        raise SystemExit("the scenario sets plant parameters: the calibration would not match")
    spin = spin_up_pure(setup, baseline=False)  # pressure at Dec 1991, R = R*
    model = ReservoirModel(setup.plant_params, setup.geometry)
    D = signals.demand(s.demand, setup.production, setup.t0 + setup.t_rel[:-1],
                       setup.step).sum(axis=1)
    prob = problem_for(model, spin.state, D, setup.step, setup.t0)
    shipped = load_geometry(setup.geometry)
    base, radius = fixed_region(shipped)
    same = ReservoirModel(setup.plant_params, base)
    assert np.array_equal(same.disc.region_weights, model.disc.region_weights)
    print(f"# geometry {Path(setup.geometry).name}: shipped floor {shipped.density.floor:g}, "
          f"width {shipped.density.width_km:g} km; seismicity region held at the circle of "
          f"{radius:.3f} km (shipped d >= {shipped.seismicity_density_at_least:g}); "
          f"{prob.n_nodes} nodes; shipped geometry's demand bound "
          f"{demand_bound(prob)[0].value:.1f}")
    print("| floor | width [km] (shipped) | history events | demand bound | "
          "pressure bound (0..35 MPa) | wall [s] (calibration + bounds) |")
    print("| --- | --- | --- | --- | --- | --- |", flush=True)
    for floor in floors:
        t = time.perf_counter()
        g = dataclasses.replace(base, density=dataclasses.replace(base.density, floor=floor))
        width = calibrate_width(g)
        events = events_for_width(g, width)
        t_cal = time.perf_counter() - t
        g = dataclasses.replace(g, density=dataclasses.replace(g.density, width_km=width))
        model2 = ReservoirModel(setup.plant_params, g)
        assert model2.disc.n_nodes == model.disc.n_nodes
        assert np.array_equal(model2.disc.mesh.mesh.p, model.disc.mesh.mesh.p)
        assert not np.array_equal(model2.gamma1, model.gamma1)
        prob2 = problem_for(model2, spin.state, D, setup.step, setup.t0)
        assert np.array_equal(prob2.w, prob.w) and np.array_equal(prob2.u0, prob.u0)
        try:  # the brentq bracket's end can round past 1 / max kappa (log1p of < -1)
            demand = f"{demand_bound(prob2)[0].value:.1f}"
        except ValueError as exc:
            demand = f"fails: {str(exc).split(';')[0]}"
        limited, _ = pressure_bound(prob2, 0.0, 35e6, budget_s=args.budget)
        t_all = time.perf_counter() - t
        label = f"{floor:g}" + (" (floor -> 0; the loader needs > 0)" if floor < 1e-3 else "")
        check = f" ({shipped.density.width_km:g})" if floor == shipped.density.floor else ""
        print(f"| {label} | {width:.3f}{check} | {events:.1f} | {demand} | "
              f"{limited.value:.1f} | {t_all:.0f} ({t_cal:.0f} + {t_all - t_cal:.0f}) |",
              flush=True)
    print(f"# total {time.perf_counter() - wall0:.0f} s")


if __name__ == "__main__":
    main()
