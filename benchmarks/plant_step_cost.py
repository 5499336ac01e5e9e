"""Per-step cost of the plant: pure model vs the ReservoirPlant FMU under fmpy, measured
in one run on this machine, for H = 1 day and refinement levels 0.. --max-level.

    python benchmarks/plant_step_cost.py [--steps 2000] [--max-level 2]
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from cosim.engine.fmu_instance import FmuInstance
from plant_fmu.build import build_plant_fmu
from plant_fmu.model import ReservoirModel
from reservoir.parameters import PlantParameters

DAY = 86400.0


def pure_cost(level: int, steps: int) -> float:
    model = ReservoirModel(PlantParameters(refinement=level))
    Q = np.full(model.n_wells, -3.0)
    model.step(Q, DAY)  # factorise outside the timing
    t0 = time.perf_counter()
    for _ in range(steps):
        model.step(Q, DAY)
        model.outputs()
    return (time.perf_counter() - t0) / steps


def fmu_cost(path, level: int, steps: int) -> float:
    with FmuInstance(path, f"bench{level}") as fmu:
        fmu.setup(0.0)
        fmu.set({"refinement": level})
        fmu.enter_initialization()
        fmu.exit_initialization()
        q = fmu.group([f"Q[{i + 1}]" for i in range(29)])
        y = fmu.group([v.name for v in fmu.description.modelVariables if v.causality == "output"])
        Q = np.full(29, -3.0)
        q.set(Q)
        fmu.step(0.0, DAY)
        t0 = time.perf_counter()
        for k in range(1, steps + 1):
            q.set(Q)
            fmu.step(k * DAY, DAY)
            y.get()
        return (time.perf_counter() - t0) / steps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--max-level", type=int, default=2)
    args = ap.parse_args()
    path = build_plant_fmu(tempfile.mkdtemp())
    print(f"{'level':>5} {'nodes':>7} {'elements':>9} {'pure us/step':>13} {'FMU us/step':>12} {'FMU/pure':>9}")
    for level in range(args.max_level + 1):
        steps = max(50, args.steps // 4**level)
        model = ReservoirModel(PlantParameters(refinement=level))
        p, f = pure_cost(level, steps), fmu_cost(path, level, steps)
        print(f"{level:>5} {model.disc.n_nodes:>7} {model.disc.mesh.n_elements:>9} "
              f"{p * 1e6:>13.1f} {f * 1e6:>12.1f} {f / p:>9.2f}")


if __name__ == "__main__":
    main()
