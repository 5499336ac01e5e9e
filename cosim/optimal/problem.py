"""The plant of a scenario as an affine map from the well schedule to the pressure field.

The plant steps the P1 system M u' + c K u = S Q by backward Euler, u_{s+1} = P u_s + dt G Q,
with P = A^-1 M, G = A^-1 S and A = M + dt c K (:mod:`plant_fmu.diffusion`). With the
generalised eigenvectors K V = M V Lambda, V^T M V = I, the same map is diagonal:

    a_{s+1} = rho * (a_s + dt V^T S Q_s),   rho = 1 / (1 + dt c lambda),   u_s = V a_s,

so a whole trajectory is one first-order recursion per mode and two dense products, and its
adjoint is the same recursion run backwards. The pressure is affine in the schedule.

The mass balance is exact on either form: w . u_{s+1} = w . u_s + dt sum_i Q_i / (beta h A),
w the reservoir-average weights (1^T M / A). So a schedule that meets the physical demand
sum_i Q_i = D_k at every step fixes the mean pressure of every step, whatever it does in
space: :meth:`Problem.mean_pressure`.

Steps: the communication step H of the scenario, cut into the plant's n equal sub-steps of
dt = H / n (``ReservoirModel.substeps``); Q is held over each communication step, and the
sub-step index s runs over all of them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.signal import lfilter

from plant_fmu.model import PlantState, ReservoirModel

#: the modal form is dense: N^2 per sub-step; above this many nodes it is refused
MAX_NODES = 1500


@dataclass
class Problem:
    """What the event functional and the bounds need of one scenario's plant, in SI units."""

    gamma1: np.ndarray  # (N,) gamma_1(x) at the nodes [1/Pa]
    gamma2: float  # [1/event]
    background_rate: float  # R* [events/s]
    w: np.ndarray  # (N,) reservoir-average weights, sum 1
    u0: np.ndarray  # (N,) pressure at the start [Pa]
    R0: np.ndarray  # (N,) seismicity rate at the start [events/s]
    events0: float  # events counted before the start
    D: np.ndarray  # (K,) physical demand sum_i Q_i of each communication step [m^3/s]
    H: float  # communication step [s]
    n_sub: int  # sub-steps per communication step
    V: np.ndarray  # (N, N) M-orthonormal eigenvectors
    rho: np.ndarray  # (N,) modal factor of one sub-step
    forcing: np.ndarray  # (N, n_wells): dt V^T S, modal forcing of one sub-step per unit Q
    a0: np.ndarray  # (N,) modal coordinates of u0
    mean_rate_of_Q: float  # d(w . u)/dt per unit of sum_i Q_i: 1 / (beta h A) [Pa/m^3]
    u_lower: float  # [Pa]
    u_upper: float  # [Pa]
    t0: float = 0.0  # start on the FMUs' clock [s]

    @property
    def dt(self) -> float:
        return self.H / self.n_sub

    @property
    def n_steps(self) -> int:
        return self.D.size

    @property
    def n_sub_total(self) -> int:
        return self.D.size * self.n_sub

    @property
    def n_nodes(self) -> int:
        return self.w.size

    @property
    def n_wells(self) -> int:
        return self.forcing.shape[1]

    def mean_pressure(self) -> np.ndarray:
        """(S + 1,) w . u_s at every sub-step, fixed by the demand (module docstring)."""
        per_sub = np.repeat(self.D, self.n_sub) * (self.dt * self.mean_rate_of_Q)
        return float(self.w @ self.u0) + np.concatenate([[0.0], np.cumsum(per_sub)])

    def block_box(self, starts: np.ndarray, q_max: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (n_blocks,) of x_b in Q_k = D_k/n + x_b so that |Q_k,i| <= q_max on
        every step of the blocks that begin at ``starts``."""
        share = self.D / self.n_wells
        lo = -q_max - np.minimum.reduceat(share, starts)
        hi = q_max - np.maximum.reduceat(share, starts)
        if np.any(lo > 0) or np.any(hi < 0):  # sum x_b = 0 needs 0 in each block's box
            raise ValueError(f"Q_max = {q_max:g} m^3/s cannot meet the demand: the wells can "
                             f"give {q_max * self.n_wells:g} m^3/s at most, the demand needs "
                             f"{np.abs(self.D).max():g}")
        return lo, hi

    def pressures(self, Q: np.ndarray) -> np.ndarray:
        """(S + 1, N) u at every sub-step under the schedule Q (K, n_wells)."""
        b = np.repeat(self.forcing @ np.asarray(Q, float).T, self.n_sub, axis=1)  # (N, S)
        a = np.empty((b.shape[0], b.shape[1] + 1))  # mode by mode, contiguous in time
        a[:, 0] = self.a0
        _recursion(self.rho, b, a[:, 1:], self.a0)
        return (self.V @ a).T

    def pull_back(self, grad_u: np.ndarray) -> np.ndarray:
        """The adjoint of :meth:`pressures`: dJ/dQ (K, n_wells) from dJ/du_s (S + 1, N),
        for any J of the trajectory (u_0 is fixed, so its row is not used)."""
        ga = self.V.T @ grad_u[:0:-1].T  # dJ/da_s, explicit part, s = S..1, (N, S)
        # mu_s = dJ/db_s = rho lambda_{s+1}, lambda_s = ga_s + mu_s: mu_{s-1} = rho (ga_s + mu_s)
        mu = np.empty_like(ga)
        _recursion(self.rho, ga, mu, np.zeros_like(self.rho))
        per_sub = (mu[:, ::-1].T @ self.forcing)  # (S, n_wells), s = 0..S-1
        return per_sub.reshape(self.n_steps, self.n_sub, -1).sum(axis=1)


def _recursion(rho: np.ndarray, b: np.ndarray, out: np.ndarray, a0: np.ndarray) -> None:
    """out[:, s] = a_{s+1} of a_{s+1} = rho (a_s + b[:, s]), a_0 = a0: one filter a mode
    over a long horizon, one vector step a sub-step over a short one (fewer calls)."""
    if b.shape[1] > b.shape[0]:
        for j, r in enumerate(rho):
            out[j] = lfilter([r], [1.0, -r], b[j], zi=[r * a0[j]])[0]
        return
    a = a0
    for s in range(b.shape[1]):
        a = out[:, s] = rho * (a + b[:, s])


def problem_for(model: ReservoirModel, state: PlantState, D: np.ndarray, H: float,
                t0: float = 0.0) -> Problem:
    """The problem of ``model`` started from ``state``, over the demand samples D (K,)."""
    if model.disc.n_nodes > MAX_NODES:
        raise ValueError(f"the optimiser's modal form is dense: {model.disc.n_nodes} nodes "
                         f"is more than {MAX_NODES} (use refinement 0 or 1)")
    p, disc = model.params, model.disc
    n_sub, dt = model.substeps(H)
    lam, V = scipy.linalg.eigh(disc.K.toarray(), disc.M.toarray())
    lam = np.maximum(lam, 0.0)  # K is positive semi-definite; the constant mode is 0
    S = disc.F / (p.compressibility * p.thickness)
    u0 = np.asarray(state.u, float)
    return Problem(
        gamma1=np.asarray(model.gamma1, float), gamma2=p.gamma2,
        background_rate=p.background_rate, w=np.asarray(disc.mean_weights, float),
        u0=u0, R0=np.asarray(state.R, float), events0=float(state.events),
        D=np.asarray(D, float), H=float(H), n_sub=n_sub, V=V,
        rho=1.0 / (1.0 + dt * p.diffusivity * lam), forcing=dt * (V.T @ S),
        a0=V.T @ (disc.M @ u0),
        mean_rate_of_Q=1.0 / (p.compressibility * p.thickness * disc.area),
        u_lower=float(getattr(p, "u_lower", 0.0)), u_upper=float(getattr(p, "u_upper", 35e6)),
        t0=float(t0))


def coarse_problem(model: ReservoirModel, state: PlantState, D: np.ndarray, H: float,
                   factor: int) -> Problem:
    """The same plant on steps of ``factor`` H (one backward-Euler step each, D averaged
    over them; a last partial step is dropped): a cheap problem whose optimum starts the
    optimiser near the fine one (:func:`cosim.optimal.schedule.optimise`)."""
    from dataclasses import replace
    k = D.size // factor
    coarse = ReservoirModel(replace(model.params, max_step=factor * H), model.geometry)
    return problem_for(coarse, state, D[:k * factor].reshape(k, factor).mean(axis=1),
                       factor * H)
