"""The problems of cosim.optimal, built once for the package: scenario 1 (feasible) over
one year from its spin-up, the same problem cut to its first 60 and 30 days, 30 days of
three plant sub-steps a day; and the optima and bounds that several tests share."""
from __future__ import annotations

import pytest

from tests.optimal.helpers import YEAR, build, equal_split, first_days


@pytest.fixture(scope="package", autouse=True)
def one_blas_thread():
    """The modal products are small dense ones: on a shared machine two BLAS threads make
    them several times slower, so these tests use one, as simulate() does."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="package")
def year(one_blas_thread):
    """The one-year problem with the spin-up state and the plant model it came from."""
    return build(1 * YEAR)


@pytest.fixture(scope="package")
def p_year(year):
    return year.problem


@pytest.fixture(scope="package")
def p60(p_year):
    return first_days(p_year, 60)


@pytest.fixture(scope="package")
def p30(p_year):
    return first_days(p_year, 30)


# ----- optima and bounds shared by the bound and schedule tests ---------------------------
@pytest.fixture(scope="package")
def opt60(p60):
    """The unlimited optimum over 60 days in 30-day blocks, run to convergence."""
    from cosim.optimal.schedule import optimise
    return optimise(p60, block_steps=30)


@pytest.fixture(scope="package")
def opt30_box(p30):
    """The optimum over 30 days in one block with |Q_i| <= 3 m^3/s (the limit binds)."""
    from cosim.optimal.schedule import optimise
    return optimise(p30, block_steps=30, q_max=3.0)


@pytest.fixture(scope="package")
def limits30(p30):
    """(u_lower, u_upper) that bind over 30 days: u_lower above the lowest pressure of the
    equal split, below the start's lowest and below the final mean pressure (which every
    schedule that meets the demand reaches, so above it no schedule would be feasible)."""
    from cosim.optimal.events import evaluate
    u_eq_min = evaluate(p30, equal_split(p30), gradient=False).u.min()
    ceiling = min(p30.mean_pressure()[-1], p30.u0.min())
    assert u_eq_min < ceiling
    return u_eq_min + 0.5 * (ceiling - u_eq_min), 35e6


@pytest.fixture(scope="package")
def pressure30(p30, limits30):
    """The pressure-limit bound over 30 days, run to convergence: (Bound, mu)."""
    from cosim.optimal.bound import pressure_bound
    return pressure_bound(p30, *limits30)


@pytest.fixture(scope="package")
def opt30_limited(p30, limits30):
    from cosim.optimal.schedule import optimise
    return optimise(p30, block_steps=30, pressure_limits=limits30, budget_s=60)


@pytest.fixture(scope="package")
def sub3(year):
    """30 days of the same scenario with the plant's max_step a third of the day: three
    sub-steps a communication step. The problem, the start and the model."""
    from dataclasses import replace
    from types import SimpleNamespace

    from cosim.optimal.problem import problem_for
    from plant_fmu.model import ReservoirModel
    model = ReservoirModel(replace(year.model.params, max_step=year.step / 3),
                           year.model.geometry)
    p = problem_for(model, year.start, year.problem.D[:30], year.step)
    assert p.n_sub == 3
    return SimpleNamespace(problem=p, start=year.start, model=model, step=year.step)
