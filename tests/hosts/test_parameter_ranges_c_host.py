"""Parameter ranges and non-finite times as a C host sees them (issue 23, items 4 and 5):
``script_host.c`` of test_statuses.py, in a process with no environment variables.

* A parameter outside its declared [min, max] is refused at fmi2ExitInitializationMode
  with fmi2Error naming it, and every later doStep says why. Before the ranges, 1e308
  for diffusivity, initial_pressure, background_rate or gamma1_max initialised and then
  every doStep returned fmi2Discard with fmi2Terminated false, on which fmusim and fmpy
  retry the same step forever; and diffusivity 1e14..1e25 stepped OK to nonsense.
* A step whose result is not finite although its inputs are finite is fmi2Error (no
  retry can cure it); a non-finite input stays fmi2Discard (test_statuses.py).
* fmi2DoStep at a non-finite communication point is fmi2Error and changes nothing:
  fmi2LastSuccessfulTime stays finite, and the next step must still start at the FMU's
  time. A NaN point used to be taken, and the time became NaN.
"""
from __future__ import annotations

import math

import pytest

from tests.hosts.test_statuses import INIT, _errors, fmus, run, script_host  # noqa: F401

DAY = 86400.0


#: one host process per FMU (each one starts Python), the cases separated by fmi2Reset
OUTSIDE = {
    "plant": [("diffusivity", 1e308), ("initial_pressure", 1e308),
              ("background_rate", 1e308), ("gamma1_max", 1e308),
              ("diffusivity", 1e14),  # drift from 1e14, 1e-62 Pa at 1e18 .. 1e25
              ("diffusivity", 1e18), ("diffusivity", 1e25)],
    "controller": [("gamma10", 1e308), ("Q_max", 1e308)],
}


@pytest.mark.parametrize("fmu_name", ["plant", "controller"])
def test_a_parameter_outside_its_range_is_an_error_at_initialisation(script_host, fmus,
                                                                     fmu_name):
    script = []
    for name, value in OUTSIDE[fmu_name]:
        script += [("setup:0", "OK"), (f"setr:{{{name}}}:{value!r}", "OK"), ("enter", "OK"),
                   ("exit", "Error"),
                   (f"step:0:{DAY}", "Error"), (f"step:0:{DAY}", "Error"),  # no Discard
                   ("terminated", "OK"), ("lasttime", "OK"), ("reset", "OK")]
    got, stderr = run(script_host, fmus[fmu_name], script)
    errors = _errors(stderr)
    assert len(errors) == 3 * len(OUTSIDE[fmu_name]), stderr
    for k, (name, value) in enumerate(OUTSIDE[fmu_name]):
        first, *later = errors[3 * k:3 * k + 3]
        assert f"invalid parameters: {name} = " in first and "range" in first, first
        assert all(f"invalid parameters: {name}" in e for e in later), later
        terminated, last_time = got[9 * k + 6][2], got[9 * k + 7][2]
        assert terminated == "0" and math.isfinite(float(last_time))


@pytest.mark.parametrize("fmu_name, output, name, good", [
    ("plant", "y_u_1", "Q_1", -0.5),            # pressures beyond any double
    ("controller", "Q_1", "y_R_1", 3e-8),       # sigma_R = (y_R - r_R) / (gamma10 R*0)
])
def test_a_step_with_a_non_finite_result_from_finite_inputs_is_an_error(
        script_host, fmus, fmu_name, output, name, good):
    """1e308 is finite; the step's result is not. A retry or a shorter step gives the same:
    fmi2Error, the state unchanged, and the instance goes on with sensible inputs."""
    got, stderr = run(script_host, fmus[fmu_name], [
        *INIT, (f"getr:{{{output}}}", "OK"),
        (f"setr:{{{name}}}:1e308", "OK"), (f"step:0:{DAY}", "Error"), ("terminated", "OK"),
        ("lasttime", "OK"), (f"getr:{{{output}}}", "OK"),
        (f"setr:{{{name}}}:{good}", "OK"), (f"step:0:{DAY}", "OK"), ("lasttime", "OK"),
    ])
    assert got[3][2] == got[8][2]  # the output unchanged by the refused step
    assert got[6][2] == "0" and float(got[7][2]) == 0.0 and float(got[11][2]) == DAY
    errors = _errors(stderr)
    assert len(errors) == 1 and "finite" in errors[0], stderr
    assert "the state is unchanged" in errors[0]
    assert not [line for line in stderr.splitlines() if line.startswith("[Discard]")]


@pytest.mark.parametrize("fmu_name", ["plant", "controller"])
def test_a_non_finite_communication_point_is_an_error_and_changes_nothing(
        script_host, fmus, fmu_name):
    output = "y_u_1" if fmu_name == "plant" else "Q_1"
    points = ["nan", "inf", "-inf"]
    script = []
    for point in points:
        script += [
            *INIT, (f"getr:{{{output}}}", "OK"),
            (f"step:{point}:{DAY}", "Error"), ("lasttime", "OK"),
            (f"getr:{{{output}}}", "OK"),
            (f"step:0:{DAY}", "OK"), ("lasttime", "OK"),
            (f"step:{point}:{DAY}", "Error"), ("lasttime", "OK"),
            (f"step:{3 * DAY}:{DAY}", "Error"),  # still: a step starts at the FMU's time
            (f"step:{DAY}:{DAY}", "OK"), ("lasttime", "OK"), ("reset", "OK")]
    got, stderr = run(script_host, fmus[fmu_name], script)
    errors = _errors(stderr)
    assert len(errors) == 3 * len(points), stderr
    n = len(script) // len(points)
    for k, point in enumerate(points):
        block = got[n * k:n * (k + 1)]
        assert block[3][2] == block[6][2]  # the refused step changed no output
        assert [float(block[i][2]) for i in (5, 8, 10, 13)] == [0.0, DAY, DAY, 2 * DAY]
        refused = errors[3 * k:3 * k + 2]
        assert all(f"t = {point} s is not finite" in e and "the state is unchanged" in e
                   for e in refused), refused
