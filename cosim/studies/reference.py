"""Reference results of the two FMUs: one short experiment each, run through the built FMU.

Like the ``<model>_out.csv`` of the Modelica Reference-FMUs, each FMU folder keeps the
result of one small, fixed experiment, and every build can be compared against it:

  ``plant_fmu/ReservoirPlant_ref.csv``                 :data:`PLANT`
  ``controller_fmu/SuperTwistingController_ref.csv``   :data:`CONTROLLER`

The files are a **regression guard**, not a validation: they record what the FMUs
computed when they were last regenerated, and ``tests/test_reference.py`` fails when a
build computes anything else. They are regenerated only by the explicit command

    python -m cosim.studies.reference --update [--fmus DIR]

after a change of the numerics that is meant to change the results (say why in the
commit). The experiments use the FMUs' default parameters, so a changed default changes
the reference too.

Experiments (time in s from t0 = 0, every output recorded at t0 and after every step)

* ReservoirPlant: from the default initial state (uniform ``initial_pressure``, R = R*),
  72 steps of H = 10 d (720 d, about 2 years) with the well rates held over each step

      Q_j = s_j a_j [m^3/s],   s_j = +1 (inject) for odd j, -1 (extract) for even j,
                               a_j = 1 + ((j - 1) mod 4) in {1, 2, 3, 4},

  for t < 360 d, and -Q_j (injectors and producers swapped) from t = 360 d on.
* SuperTwistingController: 200 steps of H = 1 d with constant references
  r_u[i] = 34.5 MPa, r_R[1] = R* = 0.99 events/yr, the measurements decaying sinusoids
  around them (tau = 60 d, period 50 d, phase phi_i = (i - 1) pi / 3 for region i,
  the seismicity region last)

      y_u[i](t) = r_u[i] + 0.5 MPa e^{-t/tau} sin(2 pi t / 50 d + phi_i),
      y_R[1](t) = r_R[1] (1 + 0.5 e^{-t/tau} sin(2 pi t / 50 d + phi_6)),

  and one demand row D[1] = -3 m^3/s (net extraction), D[2] = 0 (default n_demand = 1),
  no feedforward (Q_ff[j] = 0, the inputs' default).
  The inputs are named from the FMU's model description; the ones set before
  doStep(t, H) are the samples at t + H (see :mod:`controller_fmu.fmu`).

CSV: one header line (``time`` and the output names, written with :mod:`csv`, so a
name with a comma would be quoted), then one row per communication point, every value
written with ``repr`` (the shortest string that reads back to the same double).
Integer outputs (``limit_active``) follow the Real ones and are written as floats.

Comparison (:func:`compare`): the same columns and the same time grid exactly, and every
value within ``|got - ref| <= RTOL |ref| + RTOL scale`` with RTOL = 1e-9 and ``scale``
the column's own largest magnitude, or for ``demand_residual`` (round-off only) that of
the well rates Q (:func:`column_scales`). On one machine the FMUs are
deterministic and agree to the last bit; on another, BLAS and LAPACK may sum in another
order, which moves results by round-off (1e-16 relative per operation, grown by the
conditioning of a few hundred steps) and by nothing near 1e-9.
"""

# Over 300 lines, for a reason: each FMU's reference experiment is its inputs, its driver
# and its comparison with scale rules; the two FMUs' experiments and the command that checks
# or rewrites them belong together, and tests import the drivers.

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reservoir.parameters import PlantParameters
from reservoir.units import MPA, SECONDS_PER_DAY

from ..files import atomic_write
from ..engine.fmu_instance import FmuInstance

ROOT = Path(__file__).resolve().parents[2]
DAY = SECONDS_PER_DAY


@dataclass(frozen=True)
class Experiment:
    model: str  # the model identifier
    csv: Path
    build: Callable[[Path], Path]  # out_dir -> path of the (re)built FMU
    drive: Callable[[FmuInstance], list[list[float]]]
    summary: str
    #: columns whose tolerance scale is another family's magnitude (:func:`column_scales`)
    scale_from: dict[str, str] = field(default_factory=dict)


def _outputs(inst: FmuInstance) -> tuple[list[str], list[str]]:
    """(Real output names, Integer output names) in model-description order."""
    out = [v for v in inst.description.modelVariables if v.causality == "output"]
    return [v.name for v in out if v.type == "Real"], [v.name for v in out if v.type != "Real"]


def output_names(inst: FmuInstance) -> list[str]:
    """The recorded columns after ``time``: the Real outputs, then the Integer ones."""
    reals, integers = _outputs(inst)
    return reals + integers


class _Recorder:
    def __init__(self, inst: FmuInstance):
        self.inst = inst
        reals, self.integers = _outputs(inst)
        self.reals = inst.group(reals)
        self.integer_vrs = [inst.vr(n) for n in self.integers]
        self.rows: list[list[float]] = []

    def record(self, t: float) -> None:
        row = [t] + self.reals.get().tolist()
        if self.integer_vrs:
            got: list[int] = []
            self.inst.call("fmi2GetInteger",
                           lambda: got.extend(self.inst.fmu.getInteger(self.integer_vrs)))
            row += [float(v) for v in got]
        self.rows.append(row)


# ----- ReservoirPlant ---------------------------------------------------------------------

PLANT_STEP = 10 * DAY
PLANT_STEPS = 72
PLANT_SWITCH = 360 * DAY


def plant_rates(n_wells: int, t: float) -> np.ndarray:
    """Q [m^3/s] held over the step that starts at ``t`` (module docstring)."""
    j = np.arange(1, n_wells + 1)
    q = np.where(j % 2 == 1, 1.0, -1.0) * (1.0 + (j - 1) % 4)
    return q if t < PLANT_SWITCH else -q


def _drive_plant(inst: FmuInstance) -> list[list[float]]:
    q_names = [v.name for v in inst.description.modelVariables if v.causality == "input"]
    rec = _Recorder(inst)
    inst.setup(0.0, PLANT_STEPS * PLANT_STEP)
    inst.enter_initialization()
    inst.exit_initialization()
    rec.record(0.0)
    q = inst.group(q_names)
    for k in range(PLANT_STEPS):
        t = k * PLANT_STEP
        q.set(plant_rates(len(q_names), t))
        inst.step(t, PLANT_STEP)
        rec.record((k + 1) * PLANT_STEP)
    return rec.rows


# ----- SuperTwistingController --------------------------------------------------------------

CONTROLLER_STEP = DAY
CONTROLLER_STEPS = 200
_P = PlantParameters()
REFERENCE_PRESSURE = 34.5 * MPA
PRESSURE_AMPLITUDE = 0.5 * MPA
RATE_AMPLITUDE = 0.5  # relative to r_R
DECAY = 60 * DAY
PERIOD = 50 * DAY
DEMAND = -3.0  # m^3/s, row 1


def controller_inputs(names: list[str], t: float) -> np.ndarray:
    """The inputs ``names`` at time ``t`` (module docstring); an unknown name is an error."""
    m_u = sum(n.startswith("y_u[") for n in names)
    envelope = math.exp(-t / DECAY)

    def wave(i: int) -> float:  # region i = 1..m_u, m_u + 1 the seismicity region
        return envelope * math.sin(2 * math.pi * t / PERIOD + (i - 1) * math.pi / 3)

    def signal(group: str, i: int) -> float | None:
        if group == "y_u":
            return REFERENCE_PRESSURE + PRESSURE_AMPLITUDE * wave(i)
        if group == "y_R":
            return _P.background_rate * (1 + RATE_AMPLITUDE * wave(m_u + i))
        return {"r_u": REFERENCE_PRESSURE, "r_R": _P.background_rate,
                "D": DEMAND if i == 1 else 0.0, "Q_ff": 0.0}.get(group)

    values = []
    for name in names:
        group, _, index = name.rstrip("]").partition("[")
        value = signal(group, int(index)) if index.isdigit() else None
        if value is None:
            raise ValueError(f"controller input {name!r}: no signal for it in "
                             f"cosim.studies.reference (the experiment knows y_u, y_R, r_u, "
                             f"r_R, D, Q_ff)")
        values.append(value)
    return np.array(values)


def _drive_controller(inst: FmuInstance) -> list[list[float]]:
    names = [v.name for v in inst.description.modelVariables if v.causality == "input"]
    rec = _Recorder(inst)
    inputs = inst.group(names)
    inst.setup(0.0, CONTROLLER_STEPS * CONTROLLER_STEP)
    inst.enter_initialization()
    inputs.set(controller_inputs(names, 0.0))
    inst.exit_initialization()
    rec.record(0.0)
    for k in range(CONTROLLER_STEPS):
        t = k * CONTROLLER_STEP
        inputs.set(controller_inputs(names, (k + 1) * CONTROLLER_STEP))  # samples at t + H
        inst.step(t, CONTROLLER_STEP)
        rec.record((k + 1) * CONTROLLER_STEP)
    return rec.rows


def _build_plant(out_dir: Path) -> Path:
    from plant_fmu.build import build_plant_fmu
    return build_plant_fmu(out_dir)


def _build_controller(out_dir: Path) -> Path:
    from controller_fmu.build import build_controller_fmu
    return build_controller_fmu(out_dir)


PLANT = Experiment("ReservoirPlant", ROOT / "plant_fmu" / "ReservoirPlant_ref.csv",
                   _build_plant, _drive_plant,
                   f"{PLANT_STEPS} steps of {PLANT_STEP / DAY:g} d from the default initial "
                   f"state, alternating injectors and producers of 1-4 m3/s, swapped at "
                   f"{PLANT_SWITCH / DAY:g} d")
CONTROLLER = Experiment("SuperTwistingController",
                        ROOT / "controller_fmu" / "SuperTwistingController_ref.csv",
                        _build_controller, _drive_controller,
                        f"{CONTROLLER_STEPS} steps of {CONTROLLER_STEP / DAY:g} d, measurements "
                        f"decaying sinusoids around constant references, D[1] = {DEMAND:g} m3/s",
                        scale_from={"demand_residual": "Q"})
EXPERIMENTS = {e.model: e for e in (PLANT, CONTROLLER)}

#: relative tolerance of :func:`compare` against the reference (see tests/test_reference.py)
RTOL = 1e-9


def experiment(model: str) -> Experiment:
    try:
        return EXPERIMENTS[model]
    except KeyError:
        raise ValueError(f"no reference experiment for {model!r}; known: "
                         f"{', '.join(EXPERIMENTS)}") from None


# ----- running, files, comparing ------------------------------------------------------------

def run_experiment(model: str, fmu_path: str | Path) -> tuple[list[str], list[list[float]]]:
    """(column names, rows) of ``model``'s experiment through the FMU at ``fmu_path``."""
    exp = experiment(model)
    with FmuInstance(fmu_path, f"{model}_reference") as inst:
        md_model = inst.description.coSimulation.modelIdentifier
        if md_model != model:
            raise ValueError(f"{fmu_path}: model identifier {md_model!r}, expected {model!r}")
        names = ["time"] + output_names(inst)
        rows = exp.drive(inst)
    return names, rows


def to_csv(names: list[str], rows: list[list[float]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    writer.writerows([repr(float(v)) for v in row] for row in rows)
    return out.getvalue()


def read_reference(model: str, path: str | Path | None = None) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of the committed reference CSV of ``model``."""
    path = Path(path) if path is not None else experiment(model).csv
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            names = next(reader)
            rows = np.array([[float(v) for v in row] for row in reader], dtype=float)
    except (OSError, StopIteration, ValueError) as exc:
        raise ValueError(f"cannot read the reference {path}: {exc} (regenerate it with "
                         f"'python -m cosim.studies.reference --update')") from None
    return names, rows.reshape(-1, len(names))


def column_scales(names: list[str], rows: np.ndarray, scale_from: dict[str, str]
                  ) -> np.ndarray:
    """Per column, the magnitude its round-off is relative to: the largest |value| of
    the column over the run, or for a column ``x[i]`` with ``scale_from["x"] = "y"``
    the largest |value| of all columns ``y[...]``; 1 (in the column's unit) when that is 0.

    The override is for outputs that are round-off only: ``demand_residual = W Q - D``
    is 1e-16 m3/s of noise whose size is set by the well rates Q, not by itself; another
    machine's BLAS changes that noise by 100 % of its own size but by 1e-16 of Q's."""
    largest = np.abs(rows).max(axis=0) if len(rows) else np.zeros(len(names))
    base = [n.split("[")[0] for n in names]
    scales = largest.copy()
    for c, b in enumerate(base):
        if b in scale_from:
            family = [k for k, other in enumerate(base) if other == scale_from[b]]
            if not family:
                raise ValueError(f"column {names[c]}: no columns {scale_from[b]}[...] to "
                                 f"take its scale from")
            scales[c] = largest[family].max()
    return np.where(scales > 0, scales, 1.0)


def deviation(got: np.ndarray, ref: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Per cell |got - ref| / (|ref| + scale of its column), so that ``<= rtol`` means
    ``|got - ref| <= rtol |ref| + atol`` with atol = rtol * :func:`column_scales`."""
    return np.abs(got - ref) / (np.abs(ref) + scales)


def compare(model: str, fmu_path: str | Path, reference: str | Path | None = None) -> float:
    """The largest relative deviation (:func:`deviation`) of the FMU's run from the
    reference CSV. Other columns or another time grid are a ValueError."""
    exp = experiment(model)
    ref_names, ref = read_reference(model, reference)
    names, rows = run_experiment(model, fmu_path)
    got = np.array(rows, dtype=float).reshape(-1, len(names))
    if names != ref_names:
        missing = [n for n in ref_names if n not in names]
        extra = [n for n in names if n not in ref_names]
        raise ValueError(f"{model}: the FMU's outputs differ from the reference columns "
                         f"(missing {missing}, new {extra}); regenerate the reference with "
                         f"'python -m cosim.studies.reference --update' if this is intended")
    if got.shape != ref.shape or not np.array_equal(got[:, 0], ref[:, 0]):
        raise ValueError(f"{model}: {got.shape[0]} rows on another time grid than the "
                         f"reference's {ref.shape[0]}")
    return float(deviation(got, ref, column_scales(names, ref, exp.scale_from)).max())


def _write(path: Path, text: str) -> None:
    """Write ``text`` atomically: a reader never sees half a reference."""
    atomic_write(path, text)


def update(fmu_dir: str | Path) -> list[Path]:
    """(Re)build the FMUs in ``fmu_dir`` when stale, rerun both experiments and rewrite
    the reference CSVs; returns their paths."""
    written = []
    for exp in EXPERIMENTS.values():
        names, rows = run_experiment(exp.model, exp.build(Path(fmu_dir)))
        _write(exp.csv, to_csv(names, rows))
        written.append(exp.csv)
    return written


# ----- the closed-loop scenarios -----------------------------------------------------------

#: the 31-year built-in scenarios whose summaries are pinned (``--scenarios``)
SCENARIOS = ("scenario-1", "scenario-2")
SCENARIO_REFERENCE = Path(__file__).parents[1] / "scenarios" / "builtin" \
    / "reference_summaries.json"
#: the summary entries pinned: counts, errors, demand and balance (not wall times)
PINNED = ("events", "events_uncontrolled", "pressure_error_max_after_transient_MPa",
          "pressure_error_mean_after_transient_MPa",
          "sr_deviation_max_after_transient_events_per_yr",
          "sr_deviation_mean_after_transient_events_per_yr", "error_norm_max_final_year_MPa",
          "balance_gap_Mm3", "u_mean_end_MPa", "well_rate_max_m3_per_s", "steps")
#: 31 years of a discontinuous law: round-off (1e-16) can grow by the loop's sensitivity
#: over 11323 steps; 1e-6 is far above that on one machine (bitwise equal) and far below
#: any change of the numerics a user would care about
SCENARIO_RTOL = 1e-6


def scenario_summaries(fmu_dir: str | Path) -> dict[str, dict]:
    from ..engine.simulation import simulate
    return {name: _pinned(simulate(name, fmus=fmu_dir, record=False).summary)
            for name in SCENARIOS}


def _pinned(summary: dict) -> dict:
    return {k: summary[k] for k in PINNED}


def scenario_deviations(name: str, summary: dict) -> dict[str, float]:
    """The relative deviation of each pinned entry of ``summary`` from the reference."""
    import json
    ref = json.loads(SCENARIO_REFERENCE.read_text())[name]
    return {k: abs(summary[k] - ref[k]) / max(abs(ref[k]), 1e-300) for k in PINNED}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cosim.studies.reference",
                                description="Compare the built FMUs with their reference "
                                            "results, or regenerate the references.")
    p.add_argument("--update", action="store_true",
                   help="rerun the experiments and rewrite the reference CSVs")
    p.add_argument("--fmus", type=Path, default=Path("fmus"),
                   help="where the FMUs are built or reused (default: fmus)")
    p.add_argument("--scenarios", action="store_true",
                   help="also the 31-year summaries of scenario-1 and scenario-2 (about "
                        "10 s)")
    args = p.parse_args(argv)
    if args.update:
        for path in update(args.fmus):
            print(f"wrote {path}")
        if args.scenarios:
            import json
            _write(SCENARIO_REFERENCE, json.dumps(scenario_summaries(args.fmus), indent=2)
                   + "\n")
            print(f"wrote {SCENARIO_REFERENCE}")
        return 0
    worst = 0.0
    for exp in EXPERIMENTS.values():
        d = compare(exp.model, exp.build(args.fmus))
        ok = d <= RTOL
        worst = max(worst, d)
        print(f"{exp.model}: max relative deviation {d:.3g} "
              f"({'ok' if ok else 'FAILS'}, rtol {RTOL:g}): {exp.summary}")
    failed = worst > RTOL
    if args.scenarios:
        from ..engine.simulation import simulate
        for name in SCENARIOS:
            dev = scenario_deviations(name, simulate(name, fmus=args.fmus,
                                                     record=False).summary)
            d = max(dev.values())
            failed |= d > SCENARIO_RTOL
            print(f"{name}: max relative deviation {d:.3g} of the pinned summary "
                  f"({'ok' if d <= SCENARIO_RTOL else 'FAILS'}, rtol {SCENARIO_RTOL:g})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
