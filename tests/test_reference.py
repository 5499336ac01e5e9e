"""Each built FMU against its committed reference result (:mod:`cosim.studies.reference`).

A regression guard in the manner of the Modelica Reference-FMUs: the short experiment of
each FMU is run through the FMU built for this session and compared with
``plant_fmu/ReservoirPlant_ref.csv`` and ``controller_fmu/SuperTwistingController_ref.csv``.
A failure means the FMU now computes something else. If that is intended, regenerate the
references with ``python -m cosim.studies.reference --update`` and say why in the commit.

Tolerance: |got - ref| <= rtol |ref| + atol with rtol = 1e-9 and, per column,
atol = rtol * (the column's largest |value| over the run; for demand_residual, which is
round-off only, the largest well rate |Q|). On one machine the FMUs are deterministic and
the deviation is exactly 0. Between machines BLAS/LAPACK (the sparse LU of the plant, the
SVD and pseudo-inverses of the controller) may round differently: 1e-16 per operation,
grown by a few hundred well-conditioned steps, far below 1e-9. The absolute part keeps
a column that crosses zero (sigma, nu, Q) from being held to a relative precision it
cannot have at its zeros; scaling it per column keeps the small columns (the seismicity
rate, 3e-8 1/s; sigma_R, a few Pa) as tightly checked as the large ones (pressures, 3.5e7 Pa).
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from cosim.studies import reference

FIXTURES = {"ReservoirPlant": "plant_fmu_path",
            "SuperTwistingController": "controller_fmu_path"}
UPDATE = "python -m cosim.studies.reference --update"


@pytest.fixture(params=sorted(FIXTURES))
def model_and_fmu(request):
    return request.param, request.getfixturevalue(FIXTURES[request.param])


def test_rtol_is_the_documented_one():
    assert reference.RTOL == 1e-9


def test_fmu_reproduces_its_reference(model_and_fmu):
    model, path = model_and_fmu
    d = reference.compare(model, path)
    assert d <= reference.RTOL, (f"{model}: max relative deviation {d:.3g} from "
                                 f"{reference.experiment(model).csv.name} (rtol "
                                 f"{reference.RTOL:g}); if the change is intended, run "
                                 f"'{UPDATE}'")


def test_reference_file_is_well_formed(model_and_fmu):
    model, path = model_and_fmu
    names, rows = reference.read_reference(model)
    with open(reference.experiment(model).csv, newline="") as f:
        header = next(csv.reader(f))
    assert names == header and names[0] == "time"
    from cosim.engine.fmu_instance import FmuInstance
    with FmuInstance(path, "names") as inst:
        assert names[1:] == reference.output_names(inst)  # every output, nothing else
    steps = {"ReservoirPlant": (reference.PLANT_STEPS, reference.PLANT_STEP),
             "SuperTwistingController": (reference.CONTROLLER_STEPS,
                                         reference.CONTROLLER_STEP)}[model]
    np.testing.assert_array_equal(rows[:, 0], np.arange(steps[0] + 1) * steps[1])
    assert np.isfinite(rows).all()
    moving = np.ptp(rows[:, 1:], axis=0) > 0  # the experiment excites the outputs
    # except: the plant's field never falls below u_lower = 0 from 35 MPa in 720 days
    # (the FMU-vs-model tests cover area_below), the controller's unused demand row and
    # its rate limit, off by default
    still = {"ReservoirPlant": {"area_below"},
             "SuperTwistingController": {"demand_residual[2]", "limit_active"}}[model]
    assert {n for n, m in zip(names[1:], moving) if not m} <= still


def test_csv_round_trips_exactly(tmp_path):
    names = ["time", "a[1]", "B0_incidence[6,28]"]
    rows = [[0.0, 0.1, 1 / 3], [86400.0, -2.5e-300, np.nextafter(1.0, 2.0)]]
    path = tmp_path / "x.csv"
    path.write_text(reference.to_csv(names, rows))
    assert path.read_text().splitlines()[0] == 'time,a[1],"B0_incidence[6,28]"'
    got_names, got = reference.read_reference("ReservoirPlant", path)
    assert got_names == names
    assert got.tolist() == rows  # repr: every double reads back bit for bit


def test_compare_detects_a_deviation_just_above_the_tolerance(tmp_path, plant_fmu_path):
    names, rows = reference.read_reference("ReservoirPlant")
    k, c = len(rows) // 2, names.index("y_R[1]")
    scale = np.abs(rows[:, c]).max()
    rows[k, c] += 3 * reference.RTOL * (abs(rows[k, c]) + scale)
    path = tmp_path / "perturbed.csv"
    path.write_text(reference.to_csv(names, rows.tolist()))
    d = reference.compare("ReservoirPlant", plant_fmu_path, path)
    assert 2.5 * reference.RTOL < d < 3.5 * reference.RTOL


def test_residual_columns_take_the_scale_of_the_well_rates():
    names = ["time", "Q[1]", "Q[2]", "demand_residual[1]", "demand_residual[2]"]
    rows = np.array([[0.0, 0.5, -2.0, 1e-16, 0.0], [1.0, 0.1, 0.3, -4e-16, 0.0]])
    scales = reference.column_scales(names, rows, {"demand_residual": "Q"})
    np.testing.assert_array_equal(scales, [1.0, 0.5, 2.0, 2.0, 2.0])
    assert reference.column_scales(names, rows, {})[4] == 1.0  # an all-zero column
