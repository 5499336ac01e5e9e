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
  over the rows), which is R* t for any region at background, whatever its size.
"""
from __future__ import annotations

import numpy as np

from reservoir.units import SECONDS_PER_YEAR

from .observers import Observer, RunInfo

MPA = 1e6


class LoopMetrics(Observer):
    """An observer (:mod:`cosim.observers`) of every row of a closed-loop run."""

    def __init__(self, m_u: int, n_wells: int, n_r: int, W: np.ndarray, gamma10: float,
                 R0star: float, transient: float, step: float, t_end: float,
                 region_names: tuple[str, ...] = ()):
        self.m_u, self.n_wells, self.n_r = m_u, n_wells, n_r
        self.W = np.asarray(W, float).reshape(n_r, n_wells)
        self.sigma_R_scale = 1.0 / (gamma10 * R0star)
        self.transient, self.step, self.t_end = transient, step, t_end
        self.region_names = tuple(region_names)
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
        self.events, self.u_mean = c["plant.events"], c["plant.u_mean"]
        self.by_region = [c[f"plant.events_region[{i + 1}]"]
                          for i in range(len(self.region_names))]

    def on_block(self, k0: int, block: np.ndarray) -> None:
        a = self.acc
        if self.first is None:
            self.first = block[0].copy()
        else:  # the trapezoid from the previous block's last row
            a["y_R_integral"] += 0.5 * float(block[0, self.t] - self.last[self.t]) * float(
                block[0, self.y_R] + self.last[self.y_R])
        self.last = block[-1].copy()
        t = block[:, self.t]
        a["y_R_integral"] += float(np.sum(0.5 * np.diff(t) * (block[1:, self.y_R]
                                                              + block[:-1, self.y_R])))
        e_u = block[:, self.y_u] - block[:, self.r_u]
        e_R = block[:, self.y_R] - block[:, self.r_R]
        norm = np.sqrt(np.sum(e_u**2, axis=1) + (e_R * self.sigma_R_scale) ** 2)
        Q, D = block[:, self.Q], block[:, self.D]
        residual = np.linalg.norm(Q @ self.W.T - D, axis=1) if D.shape[1] else np.zeros(len(t))
        after = t >= self.transient
        if after.any():
            a["e_u_max"] = max(a["e_u_max"], np.abs(e_u[after]).max())
            a["e_u_sum"] += np.abs(e_u[after]).mean(axis=1).sum()
            a["e_R_max"] = max(a["e_R_max"], np.abs(e_R[after]).max())
            a["e_R_sum"] += np.abs(e_R[after]).sum()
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
        a["gap"] += float(np.sum(Q[applied].sum(1) - D[applied].sum(1)) * self.step)
        a["demand_volume"] += float(np.sum(np.abs(D[applied].sum(1))) * self.step)
        a["demand_sum"] += float(np.sum(D[applied]) * self.step)
        a["n_applied"] += int(applied.sum())
        a["n_injecting"] += int(np.sum((Q[applied].sum(1) > 0) & (D[applied].sum(1) < 0)))

    def get_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(the accumulators, the first and last rows) for a checkpoint."""
        return dict(self.acc), {"first": self.first, "last": self.last}

    def set_state(self, acc: dict, rows: dict[str, np.ndarray]) -> None:
        self.acc = {k: int(acc.get(k, 0)) if k.startswith("n_") else float(acc.get(k, 0.0))
                    for k in self.acc}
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
            "events": float(self.last[self.events] - self.first[self.events]),
            "events_by_region": {name: float(self.last[c] - self.first[c])
                                 for name, c in zip(self.region_names, self.by_region)},
            "sr_region_rate_times_time_events": a["y_R_integral"],
            "net_injection_share_while_extracting": a["n_injecting"] / a["n_applied"]
            if a["n_applied"] else 0.0,
            "physical_total_Mm3": (a["demand_sum"] + a["gap"]) / 1e6,
            "u_mean_start_MPa": float(self.first[self.u_mean] / MPA),
            "u_mean_end_MPa": float(self.last[self.u_mean] / MPA),
        }
        if not a["n_after"]:
            out.update({k: None for k in out if "after_transient" in k})
        return out
