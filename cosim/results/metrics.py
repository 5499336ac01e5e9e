"""Acceptance metrics of a closed-loop run, computed at every communication point (not
only at the recorded ones) from the trace's chunks. Names and units are listed in the
docs/user-guide.md ("summary.json").

Each row k holds the plant outputs y(t_k), the controller outputs (Q_k is the command
applied over [t_k, t_k+1]) and the external inputs r(t_k), D(t_k). The errors are
recomputed here from y and r, and the demand residual from Q, D and the scenario's W, so
they do not rely on the controller's own sigma and demand_residual outputs.

  e_u = y_u - r_u [Pa],   e_R = y_R - r_R [1/s],
  ||sigma|| = || [e_u, e_R / (gamma10 R*0)] ||_2  [Pa]  (eq:error, the paper's norm),
  demand residual = ||W Q_k - D_k||_2 [m^3/s],
  demand volume = sum_k sum_r D_kr H [m^3] (< 0: net extraction),
  balance gap = sum_k (sum_j Q_kj - sum_r D_kr) H [m^3], over the applied intervals
  (t_k < t_end): how far W Q = D lets the total rate drift from the demand when W is
  not all ones; the share of those intervals with net injection (sum_j Q_kj > 0) while
  the demand extracts (sum_r D_kr < 0);
  events = N(t_end) - N(t0), the whole reservoir (int R_mean dt, the paper's count), and
  per region i its share (A_i/A) int y_i dt (the plant's ``events_region[i]``, which add
  up to ``events``); the seismicity region's rate times time, int y_R dt (trapezoidal
  over the rows), which is R* t for any region at background, whatever its size;
  the pressure limits (:class:`PressureLimits`): the lowest ``u_min`` and the highest
  ``u_max`` of the plant over every point and when, the largest ``area_below`` (below
  the plant's u_lower) and ``area_above`` (above u_upper) and when, and ``physical``:
  false if u_min < u_lower or u_max > u_upper at any point, by more than
  :data:`LIMIT_TOLERANCE` (1 kPa). P1 elements with a consistent mass matrix have no
  discrete maximum principle: extraction from a uniform field lifts a few nodes next to
  the wells by a hair (u_max = 35 MPa + 1.3 Pa after the history's first day from the
  uniform 35 MPa), which is not the physics the flag is about.

Every figure is the same whatever blocks the rows come in: a checkpoint flushes the
rows early and a resume starts a block at its k, yet a resumed run's summary equals the
uninterrupted one bit for bit. So each row's values come from elementwise operations
alone (a matrix product rounds differently with the number of rows it is given), and
the sums add row after row, in order (:func:`_sum_on`), never a block's pairwise sum.
"""
from __future__ import annotations

import math

import numpy as np

from reservoir.units import SECONDS_PER_YEAR

from .observers import Observer, RunInfo

MPA = 1e6
#: how far [Pa] beyond a pressure limit the field may go and still be ``physical``
#: (module docstring): far above the scheme's overshoot, far below what a limit means
LIMIT_TOLERANCE = 1e3


class PressureLimits(Observer):
    """The plant's field against its pressure limits over every row of a run (any run
    with the plant's ``u_min``, ``u_max``, ``area_below`` and ``area_above`` columns):
    the extremes, the largest areas beyond the limits, and when (module docstring).
    ``area`` is the reservoir's [m^2], for the areas as percentages."""

    def __init__(self, u_lower: float, u_upper: float, area: float):
        self.u_lower, self.u_upper, self.area = float(u_lower), float(u_upper), float(area)
        self.acc = dict(u_min=math.inf, u_min_t=0.0, u_max=-math.inf, u_max_t=0.0,
                        below_max=0.0, below_max_t=-1.0, above_max=0.0, above_max_t=-1.0)

    def on_start(self, run: RunInfo) -> None:
        c = run.column
        self.columns = [c["time"]] + [c[f"plant.{n}"] for n in
                                      ("u_min", "u_max", "area_below", "area_above")]

    def on_block(self, k0: int, block: np.ndarray) -> None:
        a = self.acc
        t, u_min, u_max, below, above = (block[:, c] for c in self.columns)
        # the first point of each extreme: a later equal value does not move the time
        for key, series, pick in (("u_min", u_min, np.argmin), ("u_max", u_max, np.argmax),
                                  ("below_max", below, np.argmax),
                                  ("above_max", above, np.argmax)):
            i = int(pick(series))
            better = series[i] < a[key] if key == "u_min" else series[i] > a[key]
            if better:
                a[key], a[key + "_t"] = float(series[i]), float(t[i])

    def summary(self) -> dict:
        a, yr = self.acc, SECONDS_PER_YEAR

        def when(key: str) -> dict:
            t = a[key + "_t"] if a[key + "_t"] >= 0 else None  # -1: never beyond the limit
            return {"time_s": t, "time_yr": None if t is None else t / yr}

        out = {"u_lower_MPa": self.u_lower / MPA, "u_upper_MPa": self.u_upper / MPA,
               "u_min_MPa": a["u_min"] / MPA}
        out.update({f"u_min_{k}": v for k, v in when("u_min").items()})
        out["u_max_MPa"] = a["u_max"] / MPA
        out.update({f"u_max_{k}": v for k, v in when("u_max").items()})
        for side, key in (("below", "below_max"), ("above", "above_max")):
            out[f"area_{side}_max_km2"] = a[key] / 1e6
            out[f"area_{side}_max_percent"] = 100 * a[key] / self.area
            out.update({f"area_{side}_max_{k}": v for k, v in when(key).items()})
        out["physical"] = not any(_crossed(out, side) for side in ("below", "above"))
        return out


def _crossed(summary: dict, side: str) -> bool:
    """Whether the run went ``below`` u_lower or ``above`` u_upper by more than
    :data:`LIMIT_TOLERANCE`, from the summary's entries."""
    if side == "below":
        return (summary["u_lower_MPa"] - summary["u_min_MPa"]) * MPA > LIMIT_TOLERANCE
    return (summary["u_max_MPa"] - summary["u_upper_MPa"]) * MPA > LIMIT_TOLERANCE


def limits_warning(summary: dict) -> str | None:
    """One line for a summary whose run crossed a pressure limit (``physical`` false):
    how far, when, and the largest share of the field beyond it; None otherwise."""
    if summary.get("physical", True):
        return None
    s, parts = summary, []
    for side, verb, extreme, limit in (("below", "fell", "u_min", "u_lower"),
                                       ("above", "rose", "u_max", "u_upper")):
        value, bound = s[f"{extreme}_MPa"], s[f"{limit}_MPa"]
        if _crossed(s, side):
            when = s[f"area_{side}_max_time_yr"]
            parts.append(f"u {verb} to {value:.4g} MPa ({side} {limit} = {bound:g} MPa) at "
                         f"{s[f'{extreme}_time_yr']:.1f} y; up to "
                         f"{s[f'area_{side}_max_percent']:.1f} % of the field was {side} it"
                         + (f" (at {when:.1f} y)" if when is not None else ""))
    return "not physical: " + "; ".join(parts)


class LoopMetrics(Observer):
    """An observer (:mod:`cosim.results.observers`) of every row of a closed-loop run."""

    def __init__(self, m_u: int, n_wells: int, n_r: int, W: np.ndarray, gamma10: float,
                 R0star: float, transient: float, step: float, t_end: float,
                 region_names: tuple[str, ...] = (), limits: PressureLimits | None = None):
        self.m_u, self.n_wells, self.n_r = m_u, n_wells, n_r
        self.W = np.asarray(W, float).reshape(n_r, n_wells)
        self.sigma_R_scale = 1.0 / (gamma10 * R0star)
        self.transient, self.step, self.t_end = transient, step, t_end
        self.region_names = tuple(region_names)
        #: the pressure limits, watched on the same rows (their accumulators are saved
        #: with these, prefixed ``limits.``)
        self.limits = limits
        self.first: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.acc = dict(e_u_max=0.0, e_u_sum=0.0, e_R_max=0.0, e_R_sum=0.0, n_after=0,
                        norm_max=0.0, norm_final_year_max=0.0, R_max=0.0, residual_max=0.0,
                        D_max=0.0, Q_max=0.0, gap=0.0, demand_volume=0.0, demand_sum=0.0,
                        n_applied=0, n_injecting=0, y_R_integral=0.0)

    def on_start(self, run: RunInfo) -> None:
        c, m_u, n_wells, n_r = run.column, self.m_u, self.n_wells, self.n_r
        self.t = c["time"]
        self.y_u = [c[f"plant.y_u[{i + 1}]"] for i in range(m_u)]
        self.r_u = [c[f"controller.r_u[{i + 1}]"] for i in range(m_u)]
        self.y_R, self.r_R = c["plant.y_R[1]"], c["controller.r_R[1]"]
        self.Q = [c[f"controller.Q[{j + 1}]"] for j in range(n_wells)]
        self.D = [c[f"controller.D[{r + 1}]"] for r in range(n_r)]
        # a plant not ours may give neither (cosim.engine.foreign): reported absent, not 0
        self.events, self.u_mean = c.get("plant.events"), c.get("plant.u_mean")
        self.by_region = [c[f"plant.events_region[{i + 1}]"]
                          for i in range(len(self.region_names))]
        if self.limits:
            self.limits.on_start(run)

    def on_block(self, k0: int, block: np.ndarray) -> None:
        if self.limits:
            self.limits.on_block(k0, block)
        a = self.acc
        t = block[:, self.t]
        y_R = block[:, self.y_R]
        if self.first is None:
            self.first = block[0].copy()
            dt, y_sum = np.diff(t), y_R[1:] + y_R[:-1]
        else:  # the trapezoid from the previous block's last row first
            dt = np.diff(t, prepend=self.last[self.t])
            y_sum = y_R + np.concatenate(([self.last[self.y_R]], y_R[:-1]))
        self.last = block[-1].copy()
        a["y_R_integral"] = _sum_on(a["y_R_integral"], 0.5 * dt * y_sum)
        e_u = block[:, self.y_u] - block[:, self.r_u]
        e_R = block[:, self.y_R] - block[:, self.r_R]
        norm = np.sqrt(_row_sum(e_u**2) + (e_R * self.sigma_R_scale) ** 2)
        Q, D = block[:, self.Q], block[:, self.D]
        residual = np.sqrt(_row_sum(np.column_stack(
            [_row_sum(Q * w) - D[:, r] for r, w in enumerate(self.W)]) ** 2)) \
            if D.shape[1] else np.zeros(len(t))
        after = t >= self.transient
        if after.any():
            a["e_u_max"] = max(a["e_u_max"], np.abs(e_u[after]).max())
            a["e_u_sum"] = _sum_on(a["e_u_sum"], _row_sum(np.abs(e_u[after])) / self.m_u)
            a["e_R_max"] = max(a["e_R_max"], np.abs(e_R[after]).max())
            a["e_R_sum"] = _sum_on(a["e_R_sum"], np.abs(e_R[after]))
            a["n_after"] += int(after.sum())
            a["norm_max"] = max(a["norm_max"], norm[after].max())
        final_year = t >= self.t_end - SECONDS_PER_YEAR
        if final_year.any():
            a["norm_final_year_max"] = max(a["norm_final_year_max"], norm[final_year].max())
        a["R_max"] = max(a["R_max"], block[:, self.y_R].max())
        a["residual_max"] = max(a["residual_max"], residual.max())
        a["D_max"] = max(a["D_max"], np.abs(D).max() if D.size else 0.0)
        a["Q_max"] = max(a["Q_max"], np.abs(Q).max())
        # Q_k and D_k act over [t_k, t_k+1]; the final point starts no interval.
        applied = t < self.t_end - 0.5 * self.step
        q_sum, d_sum = _row_sum(Q[applied]), _row_sum(D[applied])
        a["gap"] = _sum_on(a["gap"], (q_sum - d_sum) * self.step)
        a["demand_volume"] = _sum_on(a["demand_volume"], np.abs(d_sum) * self.step)
        a["demand_sum"] = _sum_on(a["demand_sum"], d_sum * self.step)
        a["n_applied"] += int(applied.sum())
        a["n_injecting"] += int(np.sum((q_sum > 0) & (d_sum < 0)))

    def get_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(the accumulators, the first and last rows) for a checkpoint."""
        acc = dict(self.acc)
        if self.limits:
            acc.update({f"limits.{k}": v for k, v in self.limits.acc.items()})
        return acc, {"first": self.first, "last": self.last}

    def set_state(self, acc: dict, rows: dict[str, np.ndarray]) -> None:
        self.acc = {k: int(acc.get(k, 0)) if k.startswith("n_") else float(acc.get(k, 0.0))
                    for k in self.acc}
        if self.limits:
            self.limits.acc = {k: float(acc.get(f"limits.{k}", v))
                               for k, v in self.limits.acc.items()}
        self.first, self.last = rows["first"].copy(), rows["last"].copy()

    def summary(self) -> dict:
        """The metrics; those "after the transient" are None if the run ends before it."""
        a = self.acc
        n = max(a["n_after"], 1)
        yr = SECONDS_PER_YEAR
        out = {
            "pressure_error_max_after_transient_MPa": a["e_u_max"] / MPA,
            "pressure_error_mean_after_transient_MPa": a["e_u_sum"] / n / MPA,
            "sr_deviation_max_after_transient_events_per_yr": a["e_R_max"] * yr,
            "sr_deviation_mean_after_transient_events_per_yr": a["e_R_sum"] / n * yr,
            "sr_max_events_per_yr": a["R_max"] * yr,
            "error_norm_max_after_transient_MPa": a["norm_max"] / MPA,
            "error_norm_max_final_year_MPa": a["norm_final_year_max"] / MPA,
            "demand_residual_max_m3_per_s": a["residual_max"],
            "demand_residual_max_relative": a["residual_max"] / a["D_max"] if a["D_max"] else 0.0,
            "well_rate_max_m3_per_s": a["Q_max"],
            "demand_volume_Mm3": a["demand_sum"] / 1e6,
            "balance_gap_Mm3": a["gap"] / 1e6,
            "balance_gap_relative": a["gap"] / a["demand_volume"] if a["demand_volume"] else 0.0,
            "events": None if self.events is None
            else float(self.last[self.events] - self.first[self.events]),
            "events_by_region": {name: float(self.last[c] - self.first[c])
                                 for name, c in zip(self.region_names, self.by_region)},
            "sr_region_rate_times_time_events": a["y_R_integral"],
            "net_injection_share_while_extracting": a["n_injecting"] / a["n_applied"]
            if a["n_applied"] else 0.0,
            "physical_total_Mm3": (a["demand_sum"] + a["gap"]) / 1e6,
            "u_mean_start_MPa": None if self.u_mean is None
            else float(self.first[self.u_mean] / MPA),
            "u_mean_end_MPa": None if self.u_mean is None
            else float(self.last[self.u_mean] / MPA),
        }
        if not a["n_after"]:
            out.update({k: None for k in out if "after_transient" in k})
        if self.limits:
            out.update(self.limits.summary())
        return out


def _row_sum(x: np.ndarray) -> np.ndarray:
    """Each row's sum, its columns added left to right (the same for any number of rows)."""
    out = np.zeros(len(x))
    for column in x.T:
        out = out + column
    return out


def _sum_on(total: float, values: np.ndarray) -> float:
    """``total`` plus ``values``, one after the other (a cumulative sum adds in order)."""
    return float(np.cumsum(np.concatenate(([total], values)))[-1])
