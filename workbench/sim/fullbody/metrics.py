"""The trace and the metrics of a full-body run."""

from __future__ import annotations

import numpy as np

from workbench.model.reference import CPReference
from workbench.model.walk import Walk
from workbench.sim.common import SolveLog, cp_metrics

#: ZMP tracking is also reported on averages over this window [s]: DART's rigid contacts
#: chatter at 1 ms (single-tick ZMP jumps of ~15 mm that no controller can follow)
ZMP_AVERAGE = 0.02
#: a run ends standing when its COM is slower than this [m/s]
STANDING_SPEED = 0.05

#: recorded per tick, in the loop: name -> width of its columns in `Recorder.measured` (COM x
#: (3,), CP, measured ZMP, normal forces (left, right)) and `Recorder.control` (the sensor's ZMP,
#: the desired ZMP, the COM reference)
MEASURED = {"x": 3, "xi": 2, "p_meas": 2, "fz": 2}
CONTROL = {"p_sensor": 2, "p": 2, "x_ref": 2}


def _columns(widths: dict) -> dict:
    out, k = {}, 0
    for name, w in widths.items():
        out[name] = slice(k, k + w)
        k += w
    return out


class Rows:
    """What the loop appends per tick (Python lists, no numpy call per tick): a `measured` and
    a `control` row (tuples), the sample of the sole poses tick i holds (`feet_at`), and per tick
    with contact (tick, left, right sole box transform (4, 4) or None where not in contact)."""

    def __init__(self):
        self.measured: list = []
        self.control: list = []
        self.feet_at: list = []
        self.soles: list = []


class Recorder:
    """Per-tick arrays of a run (NaN where not reached): a whole row of `measured` and of
    `control` per tick, which feet are in contact and their sole box transforms (for the ZMP
    margin, computed after the loop), and the sampled sole poses (`feet_at[i]`: the sample
    tick i holds, -1 before the first). The loop appends to `rows`; `fill` writes them into
    the arrays."""

    def __init__(self, n_ticks: int, dt: float):
        n = n_ticks + 1
        self.t = np.arange(n) * dt
        self.measured = np.full((n, sum(MEASURED.values())), np.nan)
        self.control = np.full((n, sum(CONTROL.values())), np.nan)
        self.contact = np.zeros((n, 2), bool)
        self.sole_T = np.zeros((n, 2, 4, 4))
        self.feet_samples: list = []
        self.feet_at = np.full(n, -1)
        self.zmp_margin = np.full(n, np.nan)
        self.rows = Rows()

    def fill(self) -> None:
        """The rows appended so far into the arrays (their first ticks)."""
        r = self.rows
        for arr, rows in ((self.measured, r.measured), (self.control, r.control)):
            if rows:
                arr[:len(rows)] = rows
        if r.feet_at:
            self.feet_at[:len(r.feet_at)] = r.feet_at
        for k in (0, 1):
            sel = [(i, T[k]) for i, *T in r.soles if T[k] is not None]
            if sel:
                idx = [i for i, _ in sel]
                self.sole_T[idx, k] = [T for _, T in sel]
                self.contact[idx, k] = True

    def trace(self, n: int, reference: CPReference, walk: Walk, log: SolveLog) -> dict:
        """The trace of the first n ticks: t, xi, xi_ref, x (COM xy), com_z, x_ref (the COM
        reference), p (desired ZMP), p_meas, p_sensor, p_ref, fz, zmp_margin, feet (left,
        right) x (x, y, yaw), support_lo/hi and the solve log."""
        ts = self.t[:n]
        r = {k: np.ascontiguousarray(self.measured[:n, c]) for k, c in _columns(MEASURED).items()}
        r.update({k: np.ascontiguousarray(self.control[:n, c])
                  for k, c in _columns(CONTROL).items()})
        feet = np.full((n, 2, 3), np.nan)
        at = self.feet_at[:n]
        if self.feet_samples:
            smp = np.array([(f["left"][[0, 1, 3]], f["right"][[0, 1, 3]])
                            for f in self.feet_samples])
            feet[at >= 0] = smp[at[at >= 0]]
        lo, hi = walk.bounds_of_true_polygon(ts)
        return {"t": ts, "xi": r["xi"], "xi_ref": reference.xi(ts), "x": r["x"][:, :2],
                "com_z": r["x"][:, 2], "x_ref": r["x_ref"], "p": r["p"], "p_meas": r["p_meas"],
                "p_sensor": r["p_sensor"], "p_ref": reference.zmp(ts), "fz": r["fz"],
                "zmp_margin": self.zmp_margin[:n], "feet": feet, "support_lo": lo,
                "support_hi": hi, **log.trace()}


def zmp_tracking(p_d: np.ndarray, p_meas: np.ndarray, window: int) -> tuple[float, float]:
    """RMS [m] of |p_d - p_meas| over the ticks with contact, and the same on moving averages
    over `window` ticks (NaN where there is nothing to average)."""
    zerr = p_d - p_meas
    zok = np.all(np.isfinite(zerr), axis=1)
    zn = np.linalg.norm(zerr[zok], axis=1)
    w = np.ones(window) / window
    zf = np.stack([np.convolve(np.where(zok, zerr[:, j], 0.0), w, "valid")
                   / np.maximum(np.convolve(zok.astype(float), w, "valid"), 1e-9)
                   for j in range(2)], axis=1) if len(zerr) >= window else np.zeros((0, 2))
    zfn = np.linalg.norm(zf, axis=1)
    rms = float(np.sqrt(np.mean(zn ** 2))) if len(zn) else float("nan")
    return rms, float(np.sqrt(np.mean(zfn ** 2))) if len(zfn) else float("nan")


def steps_completed(walk: Walk, t_end: float) -> int:
    """Timed steps (the closing step included) whose single support ended by t_end [s]."""
    return sum(1 for k in range(1, walk.n_steps + 1)
               if walk.step_end(k) <= t_end)


#: every walk ends with one closing step (feet together) after the steps the user asked for
#: (`walk.n_steps`, or the footprints f_2 .. f_n of a footprints walk)
N_CLOSING = 1


def step_counts(walk: Walk, t_end: float) -> dict:
    """The steps as the user wrote them: ``n_steps`` (without the closing step),
    ``steps_completed`` of those, and the closing step apart (``n_steps_closing``,
    ``closing_step_completed``)."""
    done = steps_completed(walk, t_end)
    n = walk.n_steps - N_CLOSING
    return {"steps_completed": min(done, n), "n_steps": int(n), "n_steps_closing": N_CLOSING,
            "closing_step_completed": bool(done > n)}


def qp_size(design) -> dict:
    """The size of the design's QP, as the nominal stage reports it: decision variables (both
    axes, per axis), constraint rows, horizon [s]."""
    sched = design.schedule
    return {"n_vars": sched.n_vars, "n_vars_per_axis": sched.n_vars_per_axis,
            "n_constraints": sched.n_constraints(design.mpc.ds_polygon, design.mpc.terminal),
            "horizon_s": sched.horizon}


def fullbody_metrics(tr: dict, walk: Walk, log: SolveLog, solve_period: float, dt: float,
                     fall: tuple | None, full_duration: float, final_speed: float,
                     design=None) -> dict:
    """Fall, CP and ZMP tracking, solve and walk metrics of a trace.

    Args:
        fall: (time [s], reason) of the fall, or None.
        full_duration: the design's whole walk [s] (a run that stops earlier does not end
            standing); final_speed: |COM velocity| [m/s] at the end.
        design: the design the MPC ran (with the robot's numbers), for the QP's size
            (`qp_size`); None leaves it out.
    """
    sim_t = float(tr["t"][-1]) if len(tr["t"]) else 0.0
    track, track_avg = zmp_tracking(tr["p"], tr["p_meas"], max(1, round(ZMP_AVERAGE / dt)))
    fell = fall is not None
    return {
        "fell": fell,
        "fall_time_s": float(fall[0]) if fell else None,
        "fall_reason": fall[1] if fell else "",
        **cp_metrics(tr["xi"], tr["xi_ref"]),
        "zmp_track_rms_mm": track * 1e3,
        "zmp_track_rms_20ms_mm": track_avg * 1e3,
        **log.metrics(solve_period),
        **step_counts(walk, fall[0] if fell else sim_t + 1e-9),
        **(qp_size(design) if design is not None else {}),
        "ended_standing": bool(not fell and sim_t >= full_duration - 1e-6
                               and final_speed < STANDING_SPEED),
        "sim_time_s": sim_t,
    }
