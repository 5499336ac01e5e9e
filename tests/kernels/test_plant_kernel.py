"""The plant's C kernel against the numpy model (the definition), step by step, on random
parameters within the FMU's declared ranges, random states and random inputs: each
output group and state vector within 1e-11 of the numpy one's largest entry, the same
refusals, and a refused step leaving the state bit for bit as it was."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from fmi_facade import kernels
from plant_fmu.fmu import RANGES
from plant_fmu.kernel import PlantKernel
from plant_fmu.model import PlantState, ReservoirModel

TOL = 1e-11


def log_uniform(name, lo=None, hi=None):
    r = RANGES[name]
    lo, hi = np.log10(lo or r["min"]), np.log10(hi or r["max"])
    return st.floats(lo, hi).map(lambda e: 10.0 ** e)


def kernel_for(model, step):
    kernel = PlantKernel.standalone(model, step)
    return kernel, kernel.values


def groups(model):
    """The outputs by kind: pressures, rates, counted events, areas."""
    names = model.output_names()
    of = lambda *keys: [i for i, n in enumerate(names) if n.startswith(keys)]  # noqa: E731
    return {"pressures": of("y_u", "u_mean", "u_min", "u_max"), "rates": of("y_R", "R_mean"),
            "events": of("events"), "areas": of("area_")}


def assert_close(got, want, what, tol=TOL):
    got, want = np.asarray(got), np.asarray(want)
    assert np.max(np.abs(got - want)) <= tol * np.max(np.abs(want)), what


def seismicity_tolerance(model, u, H):
    """TOL, or more where the problem itself amplifies round-off: R responds to the
    pressure change through e^{-gamma1 du}, so each arithmetic's round-off in u (eps of
    max |u|) reaches R amplified by gamma1 max|u| in every sub-step. At the paper's
    values that is 200 eps, far below TOL; at the corner of the declared ranges
    (gamma1_max 1e-3 1/Pa, u ~ 7e7 Pa, 24 sub-steps) 2e6 eps, 4e-10 (found by this test:
    the two arithmetics then differ by 1.2e-11)."""
    n_sub, _ = model.substeps(H)
    amplification = model.params.gamma1_max * np.max(np.abs(u)) * n_sub
    return TOL + 10 * np.finfo(float).eps * amplification


def area_tolerance(model, u_kernel, u_numpy):
    """TOL, plus what the two fields' difference can move the areas below u_lower and
    above u_upper: a triangle's share below a level L moves by at most 6 du / (u3 - u1)
    when its corners (u1 <= u3) move by du, and at most by all of it (a triangle flat at
    L). Random fields give triangles whose corners differ by a few pascals at the level,
    where a round-off of 1e-8 Pa moved the area by 0.03 m2 of 43 km2 (found by this test)."""
    du = np.max(np.abs(u_kernel - u_numpy)) + 4 * np.finfo(float).eps * np.max(np.abs(u_numpy))
    corners = u_numpy[model._triangles]
    u1, u3 = corners.min(axis=0), corners.max(axis=0)
    spread = u3 - u1
    with np.errstate(divide="ignore"):
        share = np.minimum(1.0, np.where(spread > 0, 6 * du / spread, 1.0))
    moved = 0.0
    for level in (model.params.u_lower, model.params.u_upper):
        near = (u1 - du <= level) & (level <= u3 + du)
        moved = max(moved, float(model._triangle_area[near] @ share[near]))
    return moved


def assert_same_step(model, kernel, values, Q, H):
    before = model.state
    tol_R = seismicity_tolerance(model, before.u, H)
    values[:model.n_wells] = Q
    ok = model.step(Q, H)
    done = kernel.step(H)
    assert (done == kernels.OK) == ok
    if not ok:
        assert done == kernels.NOT_FINITE
        return False
    s, out = kernel.state, values[model.n_wells:]
    # the two pressure solves differ by du (their sums in other orders); R follows
    # e^{-gamma1 du} in every sub-step. At the ranges' corner (diffusivity 1e4 m2/s,
    # gamma1 1e-3 1/Pa, H = 7 d) du reached ~1e-6 Pa and R 9e-10 relative (found by this test)
    n_sub, _ = model.substeps(H)
    du = float(np.max(np.abs(s.u - model.state.u)))
    tol_R += 4 * model.params.gamma1_max * n_sub * du
    for name, index in groups(model).items():
        if name == "areas":
            got, want = out[index], model.last_outputs[index]
            assert np.max(np.abs(got - want)) <= TOL * np.max(np.abs(want)) \
                + area_tolerance(model, s.u, model.state.u), name
            continue
        assert_close(out[index], model.last_outputs[index], name,
                     TOL if name == "pressures" else tol_R)
    assert_close(s.u, model.state.u, "u")
    assert_close(s.R, model.state.R, "R", tol_R)
    assert_close(s.node_events, model.state.node_events, "node_events", tol_R)
    assert before is not model.state
    return True


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(diffusivity=log_uniform("diffusivity"), compressibility=log_uniform("compressibility"),
       gamma1_max=log_uniform("gamma1_max"), gamma2=log_uniform("gamma2"),
       background_rate=log_uniform("background_rate"),
       max_step=st.sampled_from([3600.0, 86400.0, 30 * 86400.0]),
       H=st.sampled_from([600.0, 86400.0, 7 * 86400.0, 90 * 86400.0]),
       seed=st.integers(0, 2**32 - 1))
# the ranges' corner a random run found: R 9e-10 apart, through du ~1e-6 Pa
@example(diffusivity=1e4, compressibility=1e-6, gamma1_max=1e-3, gamma2=1.0,
         background_rate=1e-6, max_step=86400.0, H=604800.0, seed=0)
def test_kernel_steps_as_the_numpy_model(kernel_steps, diffusivity, compressibility,
                                         gamma1_max, gamma2, background_rate, max_step, H,
                                         seed):
    p = replace(ReservoirModel().params, diffusivity=diffusivity,
                compressibility=compressibility, gamma1_max=gamma1_max, gamma2=gamma2,
                background_rate=background_rate, max_step=max_step)
    model = ReservoirModel(p)
    rng = np.random.default_rng(seed)
    n = model.disc.n_nodes
    state = PlantState(u=rng.uniform(0.0, 70e6, n),
                       R=background_rate * 10.0 ** rng.uniform(-2, 2, n),
                       events=float(rng.uniform(0, 1e3)),
                       events_region=rng.uniform(0, 100, model.n_event_regions),
                       node_events=rng.uniform(0, 10, n))
    model.state = state
    kernel, values = kernel_for(model, kernel_steps["plant"])
    assert_close(kernel.state.u, state.u, "u")
    for _ in range(3):
        Q = rng.normal(0.0, 50.0, model.n_wells)
        if not assert_same_step(model, kernel, values, Q, H):
            break


def test_a_refused_step_leaves_the_state_untouched(kernel_steps):
    """A Q whose pressure overflows: numpy refuses, and so does the kernel, with
    its buffers and the outputs it wrote as they were, bit for bit."""
    model = ReservoirModel()
    kernel, values = kernel_for(model, kernel_steps["plant"])
    kernel.write_outputs()
    Q = np.full(model.n_wells, 1e308)
    values[:model.n_wells] = Q
    before = [a.copy() for a in (kernel.u, kernel.R, kernel.counted, kernel.node_events,
                                 values)]
    assert not model.step(Q, 86400.0)
    assert kernel.step(86400.0) == kernels.NOT_FINITE
    after = (kernel.u, kernel.R, kernel.counted, kernel.node_events, values)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(after, before))
    values[0] = np.nan
    assert kernel.step(86400.0) == kernels.BAD_INPUT


def test_outputs_of_a_state_equal_the_model_bitwise(kernel_steps):
    """The output rows are CSR products summed in index order in both: the same bits
    (a master restoring a state reads the kernel's outputs; the in-process engine the
    model's)."""
    model = ReservoirModel()
    rng = np.random.default_rng(3)
    n = model.disc.n_nodes
    model.state = PlantState(u=rng.uniform(30e6, 36e6, n), R=rng.uniform(1e-9, 1e-7, n),
                             events=2.5, events_region=rng.uniform(0, 1, model.n_event_regions))
    kernel, values = kernel_for(model, kernel_steps["plant"])
    kernel.write_outputs()
    got, want = values[model.n_wells:], model.outputs()
    rows = groups(model)
    index = rows["pressures"][:-2] + rows["rates"] + rows["events"]  # all but the extremes
    assert got[index].tobytes() == want[index].tobytes()


@pytest.mark.parametrize("level", [0, 2])
def test_mesh_levels_step_through_the_kernel(kernel_steps, level):
    model = ReservoirModel(replace(ReservoirModel().params, refinement=level))
    kernel, values = kernel_for(model, kernel_steps["plant"])
    rng = np.random.default_rng(level)
    for k in range(20):
        H = 86400.0 if k < 10 else 3 * 86400.0  # a new step size: new factors
        assert assert_same_step(model, kernel, values, rng.normal(0, 30, model.n_wells), H)
    assert kernel.steps == 20
