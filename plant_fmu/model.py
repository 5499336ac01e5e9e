"""The reservoir plant: depth-averaged pressure diffusion cascaded into a pointwise
logistic seismicity rate (paper eq:diff2D and eq:SR2D), plain numpy/scipy.

    u_t = c_hy lap u + sum_i B_i Q_i / (beta h),   grad u . n = 0 on the outline,
    R_t = R ( -gamma1(x) u_t - gamma2 (R - R*) ),   gamma1(x) = gamma1^M d(x),

u in Pa, R in events/s, Q_i in m^3/s of reservoir volume (positive = injection), t in s.
Outputs (eq:output): the region averages of u over the pressure regions, of R over the
seismicity region, the reservoir averages of u and R, the cumulative number of events
N(t) = int R_mean dt, and its share from each region, N_i(t) = (A_i / A) int y_i dt with
y_i the average of R over region i (the pressure regions, the seismicity region, then
the free remainder if the geometry has one). The regions tile the reservoir, so
sum_i N_i = N to round-off.

The counts are exact for the rate the plant steps with, u_t piecewise constant (one
value per node and backward-Euler sub-step, see :mod:`plant_fmu.seismicity`): each
sub-step integrates R at each node in closed form,

    int_0^dt R dt' = (1/gamma2) log1p( gamma2 R0 dt expm1(g) / g ),   g = alpha dt,

and the counts are the weighted sums of these node integrals (R_mean's and each
region's (A_i/A) w_i rows). Over a run of sub-steps k from R0 this is the closed form

    E = sum_n w_n (1/gamma2) ln( 1 + gamma2 R0_n sum_k dt e^{A_kn} expm1(g_kn) / g_kn ),
    A_kn = sum_{j<k} g_jn,

which is convex in the well rates (g is affine in Q, and E a weighted sum of
log-sum-exps): the optimal-operation work (:mod:`cosim.optimal`) relies on that. (The
count was the trapezoidal rule over the sub-steps until 2026-12-18: 2e-7 and 1.1e-6
relative away from the exact one on the 31-year scenarios 1 and 2.)

The state also keeps the node integrals themselves, summed since the seismicity clock
started: node_events_n = int R_n dt [events]. Since N = sum_n w_n node_events_n with the
mean weights w_n = int phi_n dA / A, the P1 field node_events / A is the events' spatial
density [1/m^2], whose integral over the reservoir is N: the map of where the events fall
(:mod:`cosim.results.event_map`). The FMU carries it in its serialised state, not as outputs.

The last outputs report the field against the pressure limits of the parameters
(u_lower, u_upper), which do not enter the dynamics: u_min and u_max, the nodal extremes
(the exact extremes of the P1 field), and area_below and area_above, the area where the
P1 field is below u_lower or above u_upper, exact per triangle (:func:`p1_area_below`)
and computed only when u_min < u_lower or u_max > u_upper (0 otherwise, at the cost of
the two extremes).

One call of :meth:`ReservoirModel.step` advances a communication step H with Q held
constant, in n = ceil(H / max_step) equal backward-Euler sub-steps, so the accuracy does
not depend on H and equal steps reuse one factorisation. The result is computed aside and
committed only if it is finite, so a refused step leaves the state untouched.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from reservoir.fem import discretization
from reservoir.geometry import DEFAULT_GEOMETRY, Geometry, load_geometry
from reservoir.parameters import PlantParameters

from .diffusion import ImplicitDiffusion
from .seismicity import logistic_integral, logistic_update

#: the outputs against the pressure limits, after the region shares (module docstring)
LIMIT_OUTPUTS = ("u_min", "u_max", "area_below", "area_above")

#: A step shorter than this [s] leaves the state as it is: the pressure changes by less
#: than its round-off, and u_t = du/dt would be round-off divided by a vanishing dt.
NEGLIGIBLE_STEP = 1e-3


@dataclass(frozen=True)
class PlantState:
    u: np.ndarray  # (N,) Pa
    R: np.ndarray  # (N,) events/s
    events: float  # cumulative events since the start
    #: cumulative events of each region (A_i/A) int y_i dt; None: zeros
    events_region: np.ndarray | None = None
    #: (N,) int R dt at each node since the seismicity clock started [events]; None:
    #: zeros. mean_weights . node_events = events, and node_events / A is the events'
    #: spatial density [1/m^2] (:mod:`cosim.results.event_map`)
    node_events: np.ndarray | None = None


def p1_area_below(corners: np.ndarray, area: np.ndarray, level: float) -> float:
    """The area where a P1 field is below ``level``: exact, triangle by triangle.

    ``corners`` (3, T) holds the field at each triangle's corners, ``area`` (T,) the
    triangles' areas. With the corner values sorted, u1 <= u2 <= u3, the part of a
    triangle below L is 0 for L <= u1, the corner triangle at u1 cut by the level line,
    (L - u1)^2 / ((u2 - u1)(u3 - u1)) of the area, for u1 < L <= u2, all but the one at
    u3, 1 - (u3 - L)^2 / ((u3 - u1)(u3 - u2)), for u2 < L < u3, and all for L >= u3 (a
    triangle flat at L has nothing strictly below it)."""
    a, b, c = corners
    lo, hi = np.minimum(a, b), np.maximum(a, b)  # the sorted corners, exactly (no sum)
    u1, u2, u3 = np.minimum(lo, c), np.maximum(lo, np.minimum(hi, c)), np.maximum(hi, c)
    with np.errstate(divide="ignore", invalid="ignore"):  # 0/0 only where not selected
        low = (level - u1) ** 2 / ((u2 - u1) * (u3 - u1))
        high = 1.0 - (u3 - level) ** 2 / ((u3 - u1) * (u3 - u2))
    share = np.where(level <= u1, 0.0,
                     np.where(level <= u2, low, np.where(level < u3, high, 1.0)))
    return float(area @ share)


class ReservoirModel:
    def __init__(self, params: PlantParameters = PlantParameters(),
                 geometry: Geometry | str | None = None):
        if geometry is None or isinstance(geometry, str):
            geometry = load_geometry(geometry or DEFAULT_GEOMETRY)
        self.params = params
        self.geometry = geometry
        self.disc = discretization(geometry, int(params.refinement))
        self.diffusion = ImplicitDiffusion(self.disc.M, self.disc.K, params.diffusivity,
                                           self.disc.F / (params.compressibility
                                                          * params.thickness))
        density = self.disc.density
        if params.density_width_scale != 1.0:
            d = geometry.density
            density = replace(d, width_km=d.width_km * params.density_width_scale)(
                self.disc.mesh.p.T / 1e3)
        self.gamma1 = params.gamma1_max * density
        # The outputs are two products a step: one with u, one with R. Rows on u: y_u
        # (w_i . u), then u_mean. Rows on R: R_mean, each region's share of it
        # (A_i / A) w_i . R (integrated into the events), then y_R = w_R . R.
        d, m_u = self.disc, geometry.n_pressure_regions
        self._of_u = np.vstack([d.region_weights[:m_u], d.mean_weights])
        self._of_R = np.vstack([d.mean_weights,
                                d.region_weights * (d.region_area / d.area)[:, None],
                                d.region_weights[m_u]])
        # Sparse rows at every level: no dense product that grows with the mesh, and
        # scipy's CSR product sums each row in index order, as the FMU's C kernel does
        # (plant_fmu/kernel.py), so both give the same outputs of the same state to the
        # last bit. (A BLAS dot sums in another order: R = R* everywhere then gave y_R
        # a relative 4e-15 from R*, enough to flip sign(sigma_R) at t0 under l = -1.)
        self._of_u, self._of_R = sp.csr_matrix(self._of_u), sp.csr_matrix(self._of_R)
        self._of_u.sort_indices()
        self._of_R.sort_indices()
        self._scratch = np.empty(d.n_nodes)  # the step's work arrays (never in a state)
        self._minus_g, self._step_integral = np.empty(d.n_nodes), np.empty(d.n_nodes)
        #: the rows of ``_of_R`` that are counted: events, then each region's share
        self._of_events = self._of_R[:-1]
        self._substeps: dict[float, tuple[int, float]] = {}
        self.m_u = geometry.n_pressure_regions
        mesh = self.disc.mesh
        self._triangles = mesh.t  # (3, T) node indices, for the areas below / above limits
        (x1, x2, x3), (y1, y2, y3) = mesh.p[:, mesh.t]
        self._triangle_area = 0.5 * np.abs((x2 - x1) * (y3 - y1) - (x3 - x1) * (y2 - y1))
        self.state = self.initial_state()

    @property
    def state(self) -> PlantState:
        return self._state

    @state.setter
    def state(self, state: PlantState) -> None:
        self._state = state
        self._outputs = self._outputs_of(state)

    @property
    def n_wells(self) -> int:
        return self.geometry.n_wells

    def initial_state(self) -> PlantState:
        n = self.disc.n_nodes
        return PlantState(u=np.full(n, self.params.initial_pressure),
                          R=np.full(n, self.params.background_rate), events=0.0)

    def at_background(self, state: PlantState | None = None) -> PlantState:
        """``state`` (default: the model's) with the seismicity clock restarted: R = R*
        at every node and no events counted (nor at any node), the pressure field kept."""
        s = self.state if state is None else state
        return PlantState(u=s.u.copy(), R=np.full_like(s.R, self.params.background_rate),
                          events=0.0)

    def substeps(self, H: float) -> tuple[int, float]:
        """(n, dt): the number of equal sub-steps of a step H, and their length."""
        found = self._substeps.get(H)
        if found is None:
            # The tolerance keeps H = k * max_step from taking k + 1 steps through round-off.
            ratio = H / self.params.max_step * (1 - 1e-12)
            n = max(1, math.ceil(ratio)) if ratio < 2**62 else 2**62  # no overflow on huge H
            found = (n, H / n)
            if len(self._substeps) > 64:  # a host that never repeats a step size
                self._substeps.clear()
            self._substeps[H] = found
        return found

    def advance(self, state: PlantState, Q: np.ndarray, H: float) -> PlantState:
        """The state after H seconds with the well fluxes Q [m^3/s] held constant."""
        if H < NEGLIGIBLE_STEP:
            return state
        return self._advance(state, np.asarray(Q, float), H)[0]

    def _advance(self, state: PlantState, Q: np.ndarray, H: float):
        # floating-point warnings off once per step: non-finite results are refused by
        # the caller, and saturation is by design (plant_fmu.seismicity)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            done = self._sub_steps(state, Q, H, exact_at_zero=False)
            out = done[1]  # R_mean, events: maybe g = 0 or g > ~700 at a node (seismicity)
            if not (math.isfinite(out[self.m_u + 2]) and math.isfinite(out[self.m_u + 3])):
                done = self._sub_steps(state, Q, H, exact_at_zero=True)
        return done

    def _sub_steps(self, state: PlantState, Q: np.ndarray, H: float, exact_at_zero: bool):
        p = self.params
        n, dt = self.substeps(H)
        stepper = self.diffusion.stepper(dt)
        forcing = stepper.forcing(Q, dt)
        u, R = state.u, state.R
        # -g = -alpha dt = gamma1 (u_new - u) - gamma2 R* dt: the rate u_t times dt, exactly
        drive_dt, gamma2_dt = p.gamma2 * p.background_rate * dt, p.gamma2 * dt
        minus_g, step_integral = self._minus_g, self._step_integral
        integral = np.zeros_like(R)  # gamma2 int R dt at each node, summed over sub-steps
        for _ in range(n):
            u_new = stepper.step(u, forcing)
            np.subtract(u_new, u, out=minus_g)
            minus_g *= self.gamma1
            minus_g -= drive_dt
            integral += logistic_integral(R, minus_g, gamma2_dt, exact_at_zero, step_integral)
            R = logistic_update(R, minus_g, gamma2_dt, exact_at_zero, self._scratch)
            u = u_new
        counted = self._counted(state)
        counted[:-1] += (self._of_events @ integral) / p.gamma2
        integral /= p.gamma2
        if state.node_events is not None:
            integral += state.node_events
        new = PlantState(u=u, R=R, events=float(counted[0]), events_region=counted[1:-1],
                         node_events=integral)
        return new, self._assemble(u, self._of_R @ R, counted)

    def step(self, Q: np.ndarray, H: float) -> bool:
        """Advance the model's own state; False (state untouched) if it would not be finite.
        Checked on the outputs: every node has a positive weight in u_mean and R_mean, so
        a non-finite node makes them non-finite."""
        if float(H) < NEGLIGIBLE_STEP:
            return True
        new, out = self._advance(self._state, np.asarray(Q, float), float(H))
        i = self.m_u + 1
        if not (math.isfinite(out[i]) and math.isfinite(out[i + 1]) and
                math.isfinite(out[i + 2])):
            return False
        self._state, self._outputs = new, out
        return True

    # ----- outputs (eq:output) -------------------------------------------------------------
    def region_pressures(self, state: PlantState | None = None) -> np.ndarray:
        return self.outputs(state)[:self.m_u]

    def seismicity_region_rate(self, state: PlantState | None = None) -> float:
        return float(self.outputs(state)[self.m_u])

    def mean_pressure(self, state: PlantState | None = None) -> float:
        return float(self.outputs(state)[self.m_u + 1])

    def mean_rate(self, state: PlantState | None = None) -> float:
        return float(self.outputs(state)[self.m_u + 2])

    @property
    def events_index(self) -> int:
        """The index of ``events`` in :meth:`outputs` (the region shares follow it)."""
        return self.m_u + 3

    @property
    def n_event_regions(self) -> int:
        return self._of_R.shape[0] - 2

    @property
    def limits_index(self) -> int:
        """The index of ``u_min`` in :meth:`outputs` (``u_max``, ``area_below`` and
        ``area_above`` follow it): after the region shares, the last four."""
        return self.events_index + 1 + self.n_event_regions

    def output_names(self) -> list[str]:
        """The names of :meth:`outputs`, as the FMU declares them."""
        m_u = self.geometry.n_pressure_regions
        return [f"y_u[{i + 1}]" for i in range(m_u)] + ["y_R[1]", "u_mean", "R_mean", "events"] \
            + [f"events_region[{i + 1}]" for i in range(self.n_event_regions)] \
            + list(LIMIT_OUTPUTS)

    def area_below(self, u: np.ndarray, level: float) -> float:
        """The area [m^2] where the P1 field ``u`` is below ``level`` (exact)."""
        return p1_area_below(u[self._triangles], self._triangle_area, level)

    def area_above(self, u: np.ndarray, level: float) -> float:
        """The area [m^2] where the P1 field ``u`` is above ``level`` (exact)."""
        return p1_area_below(-u[self._triangles], self._triangle_area, -level)

    @property
    def last_outputs(self) -> np.ndarray:
        """:meth:`outputs` of the model's state without the copy: read it, do not keep it
        (the next step replaces it)."""
        return self._outputs

    def outputs(self, state: PlantState | None = None) -> np.ndarray:
        """[y_u (m_u), y_R, u_mean, R_mean, events, events_region (one per region), u_min,
        u_max, area_below, area_above], the FMU's output order."""
        return self._outputs.copy() if state is None else self._outputs_of(state)

    def _outputs_of(self, s: PlantState) -> np.ndarray:
        return self._assemble(s.u, self._of_R @ s.R, self._counted(s))

    def _counted(self, s: PlantState) -> np.ndarray:
        """[events, events of each region, 0]: a row of ``_of_R`` each, the last (y_R)
        not counted."""
        counted = np.zeros(self._of_R.shape[0])
        counted[0] = s.events
        if s.events_region is not None:
            counted[1:-1] = s.events_region
        return counted

    def _assemble(self, u: np.ndarray, rates: np.ndarray, counted: np.ndarray) -> np.ndarray:
        """The outputs from u, the rates on R and the counted events (see __init__)."""
        m_u, k = self.m_u, self.limits_index
        out = np.empty(k + len(LIMIT_OUTPUTS))
        of_u = self._of_u @ u
        out[:m_u] = of_u[:m_u]
        out[m_u], out[m_u + 1], out[m_u + 2] = rates[-1], of_u[m_u], rates[0]
        out[m_u + 3:k] = counted[:-1]
        p = self.params
        u_min, u_max = out[k], out[k + 1] = u.min(), u.max()
        # not (u_min >= u_lower): a NaN field is refused by step() anyway
        out[k + 2] = self.area_below(u, p.u_lower) if not u_min >= p.u_lower else 0.0
        out[k + 3] = self.area_above(u, p.u_upper) if not u_max <= p.u_upper else 0.0
        return out
