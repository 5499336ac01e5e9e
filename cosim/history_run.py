"""The uncontrolled history through the ReservoirPlant FMU: the plant alone under the
historical extraction, spread equally over the wells, from 1963 to January 2023.

Writes ``results.csv`` (time in s, then one column per output named ``plant.<name>``;
the second header line gives the units) and ``summary.json``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from plant_fmu.history import load_production
from plant_fmu.uncontrolled import OBSERVED_EVENTS, WINDOW, history_steps

from .fmu_instance import FmuInstance


def run_history_fmu(fmu_path: Path, out_dir: Path, step: float, stop: float | None = None,
                    progress=None) -> dict:
    production = load_production()
    t0 = production.start
    stop = WINDOW[1] if stop is None else t0 + stop
    with FmuInstance(fmu_path, "plant") as plant:
        outputs = [v.name for v in plant.description.modelVariables if v.causality == "output"]
        units = [plant.variables[name].unit or "1" for name in outputs]
        n_wells = sum(1 for v in plant.description.modelVariables if v.causality == "input")
        q = plant.group([f"Q[{i + 1}]" for i in range(n_wells)])
        y = plant.group(outputs)
        plant.setup(t0)
        plant.enter_initialization()
        plant.exit_initialization()
        t, fluxes = history_steps(production, step, stop, n_wells)
        n = len(t) - 1
        rows = np.empty((n + 1, len(outputs) + 1))
        rows[:, 0] = t
        rows[0, 1:] = y.get()
        for k, Q in enumerate(fluxes):
            q.set(Q)
            plant.step(t[k], t[k + 1] - t[k])
            rows[k + 1, 1:] = y.get()
            if progress and k % 500 == 0:
                progress(k + 1, n)
    events = rows[:, 1 + outputs.index("events")]
    window = (max(WINDOW[0], t[0]), min(WINDOW[1], t[-1]))
    summary = {
        "events_dec1991_jan2023": float(np.interp(window[1], t, events)
                                        - np.interp(window[0], t, events)),
        "events_observed": OBSERVED_EVENTS,
        "u_mean_start_MPa": float(rows[0, 1 + outputs.index("u_mean")] / 1e6),
        "u_mean_end_MPa": float(rows[-1, 1 + outputs.index("u_mean")] / 1e6),
        "step_s": step, "steps": n,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    _atomic_write(out_dir / "results.csv", _csv(["time"] + [f"plant.{o}" for o in outputs],
                                                ["s"] + units, rows))
    _atomic_write(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def _csv(names, units, rows) -> str:
    lines = [",".join(names), ",".join(units)]
    lines += [",".join(repr(float(x)) for x in row) for row in rows]
    return "\n".join(lines) + "\n"


def _atomic_write(path: Path, text: str) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text)
    os.replace(partial, path)
