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

Demand rows: the demand may come in rows r on disjoint sets of wells S_r that together
cover every well, sum_{i in S_r} Q_k,i = D_r,k (W Q = D with W 1 on each row's wells and 0
elsewhere). ``D`` is then the total sum_r D_r,k, and every schedule that meets each row
meets the total: so whatever rests on the total alone (the mean pressure, and the bounds
of :mod:`cosim.optimal.bound` built on it) holds for the rows as well; bounds from the
total alone are valid lower bounds for the rows, if less tight. ``groups`` and ``D_rows``
give the rows; without them there is one row over all wells, D itself.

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
    #: the rows' wells S_r: disjoint index arrays covering every well; None: one row, all
    groups: tuple | None = None
    #: (K, n_r) each row's demand D_r,k, summing to D; None: one row, D itself
    D_rows: np.ndarray | None = None

    def __post_init__(self):
        if self.groups is None and self.D_rows is None:
            return
        if self.groups is None or self.D_rows is None:
            raise ValueError("demand rows need both the rows' wells (groups) and their "
                             "demand (D_rows)")
        self.groups = tuple(np.asarray(g, dtype=np.intp) for g in self.groups)
        self.D_rows = np.asarray(self.D_rows, float)
        n = self.n_wells
        if self.D_rows.shape != (self.D.size, len(self.groups)):
            raise ValueError(f"D_rows has shape {self.D_rows.shape}, expected "
                             f"({self.D.size}, {len(self.groups)}): one column a row, one "
                             f"line a step of D")
        count = np.zeros(n, int)
        for r, g in enumerate(self.groups):
            if g.size == 0 or g.min() < 0 or g.max() >= n:
                raise ValueError(f"demand row {r + 1} has no wells or wells outside 1..{n}")
            np.add.at(count, g, 1)
        if np.any(count != 1):
            i = int(np.flatnonzero(count != 1)[0])
            raise ValueError(f"well {i + 1} is in {count[i]} demand rows: the rows' wells "
                             f"must be disjoint and cover every well")
        total = self.D_rows.sum(axis=1)
        if np.abs(total - self.D).max(initial=0.0) > 1e-12 * max(np.abs(self.D_rows).max(
                initial=0.0), 1e-300):
            raise ValueError("D is not the sum of the rows' demand D_rows")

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

    @property
    def n_rows(self) -> int:
        return 1 if self.groups is None else len(self.groups)

    @property
    def well_groups(self) -> tuple:
        """The rows' wells S_r, one index array a row (one of all wells by default)."""
        return (np.arange(self.n_wells),) if self.groups is None else self.groups

    @property
    def demand_rows(self) -> np.ndarray:
        """(K, n_r) D_r,k of each row ((K, 1) D by default)."""
        return self.D[:, None] if self.D_rows is None else self.D_rows

    def share(self) -> np.ndarray:
        """(K, n) each well's equal share of its row's demand, D_r,k / |S_r| for i in S_r:
        the schedule that meets every row with its wells alike."""
        if self.groups is None:
            return np.repeat(self.D[:, None] / self.n_wells, self.n_wells, axis=1)
        out = np.empty((self.D.size, self.n_wells))
        for r, g in enumerate(self.groups):
            out[:, g] = (self.D_rows[:, r] / g.size)[:, None]
        return out

    def first_steps(self, k: int) -> "Problem":
        """The same problem (plant, start, rows) over its first ``k`` steps only."""
        from dataclasses import replace
        return replace(self, D=self.D[:k].copy(),
                       D_rows=None if self.D_rows is None else self.D_rows[:k].copy())

    def row_of_well(self) -> np.ndarray:
        """(n,) the row (0-based) each well's rate counts in."""
        row = np.zeros(self.n_wells, int)
        for r, g in enumerate(self.well_groups):
            row[g] = r
        return row

    def mean_pressure(self) -> np.ndarray:
        """(S + 1,) w . u_s at every sub-step, fixed by the demand (module docstring)."""
        per_sub = np.repeat(self.D, self.n_sub) * (self.dt * self.mean_rate_of_Q)
        return float(self.w @ self.u0) + np.concatenate([[0.0], np.cumsum(per_sub)])

    def block_box(self, starts: np.ndarray, q_max: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (n_blocks, n) of x_b in Q_k = share_k + x_b (:meth:`share`) so that
        |Q_k,i| <= q_max on every step of the blocks that begin at ``starts``; the same for
        the wells of one row. Refused, naming the row, when a row's wells cannot meet its
        demand (each row's sum of x_b = 0 needs 0 in the box of each of its wells)."""
        share = self.share()
        lo = -q_max - np.minimum.reduceat(share, starts, axis=0)
        hi = q_max - np.maximum.reduceat(share, starts, axis=0)
        bad = np.any(lo > 0, axis=0) | np.any(hi < 0, axis=0)
        if np.any(bad):
            if self.groups is None:
                raise ValueError(f"Q_max = {q_max:g} m^3/s cannot meet the demand: the wells "
                                 f"can give {q_max * self.n_wells:g} m^3/s at most, the "
                                 f"demand needs {np.abs(self.D).max():g}")
            r = int(self.row_of_well()[np.flatnonzero(bad)[0]])
            m = self.groups[r].size
            raise ValueError(f"Q_max = {q_max:g} m^3/s cannot meet the demand of row {r + 1}"
                             f" (wells {well_ranges(self.groups[r])}): its {m} wells can "
                             f"give {q_max * m:g} m^3/s at most, the row needs "
                             f"{np.abs(self.D_rows[:, r]).max():g}")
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


def well_ranges(wells) -> str:
    """1-based well numbers as ranges: [0, 1, 2, 5] -> "1-3, 6"."""
    wells = sorted(int(i) + 1 for i in wells)
    parts, start = [], None
    for j, i in enumerate(wells):
        if start is None:
            start = i
        if j + 1 == len(wells) or wells[j + 1] != i + 1:
            parts.append(f"{start}" if start == i else f"{start}-{i}")
            start = None
    return ", ".join(parts)


def _rows(D: np.ndarray, groups, n: int):
    """(D (K,), groups or None, D_rows or None) of the demand D (K,) or (K, n_r): one row
    over every well is kept as D alone, as it always was."""
    D = np.asarray(D, float)
    if D.ndim == 1:
        if groups is not None and len(groups) != 1:
            raise ValueError(f"one demand row for {len(groups)} groups of wells")
        groups = None if groups is None else tuple(groups)
        if groups is not None and np.array_equal(np.sort(groups[0]), np.arange(n)):
            groups = None
        return D, groups, (None if groups is None else D[:, None])
    if D.ndim != 2:
        raise ValueError(f"the demand must be (K,) or (K, n_r), got shape {D.shape}")
    if groups is None:
        if D.shape[1] != 1:
            raise ValueError(f"{D.shape[1]} demand rows need the wells of each (groups)")
        return D[:, 0], None, None
    if len(groups) != D.shape[1]:
        raise ValueError(f"{D.shape[1]} demand rows for {len(groups)} groups of wells")
    if len(groups) == 1 and np.array_equal(np.sort(groups[0]), np.arange(n)):
        return D[:, 0], None, None
    return D.sum(axis=1), tuple(groups), D


def problem_for(model: ReservoirModel, state: PlantState, D: np.ndarray, H: float,
                t0: float = 0.0, groups=None) -> Problem:
    """The problem of ``model`` started from ``state``, over the demand samples D: (K,),
    one row over every well, or (K, n_r), row r met by the wells ``groups[r]`` (0-based
    index arrays, disjoint, covering every well)."""
    if model.disc.n_nodes > MAX_NODES:
        raise ValueError(f"the optimiser's modal form is dense: {model.disc.n_nodes} nodes "
                         f"is more than {MAX_NODES} (use refinement 0 or 1)")
    D, groups, D_rows = _rows(D, groups, model.n_wells)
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
        D=D, H=float(H), n_sub=n_sub, V=V,
        rho=1.0 / (1.0 + dt * p.diffusivity * lam), forcing=dt * (V.T @ S),
        a0=V.T @ (disc.M @ u0),
        mean_rate_of_Q=1.0 / (p.compressibility * p.thickness * disc.area),
        u_lower=float(getattr(p, "u_lower", 0.0)), u_upper=float(getattr(p, "u_upper", 35e6)),
        t0=float(t0), groups=groups, D_rows=D_rows)


def coarse_problem(model: ReservoirModel, state: PlantState, D: np.ndarray, H: float,
                   factor: int, groups=None) -> Problem:
    """The same plant on steps of ``factor`` H (one backward-Euler step each, D, or each
    row of it, averaged over them; a last partial step is dropped): a cheap problem whose
    optimum starts the optimiser near the fine one (:func:`cosim.optimal.schedule.optimise`).
    D and ``groups`` as for :func:`problem_for`."""
    from dataclasses import replace
    D = np.asarray(D, float)
    if D.ndim == 2 and D.shape[1] == 1:
        D = D[:, 0]  # one row: averaged as D (K,), the same numbers as always
    k = D.shape[0] // factor
    coarse = ReservoirModel(replace(model.params, max_step=factor * H), model.geometry)
    return problem_for(coarse, state, D[:k * factor].reshape(k, factor, *D.shape[1:])
                       .mean(axis=1), factor * H, groups=groups)
