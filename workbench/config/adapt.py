"""Step adaptation as configuration: the kinematic region of an adapted footprint and the
checks of the ``mpc.adapt*`` keys (numpy only; the MPC of `workbench.mpc.adapt` uses it).

The region of a footprint f is a box in the frame of the foot it follows, f-1 (its nominal yaw:
the yaw of turning walks is kept, only positions adapt):

    length_min <= (R(yaw_{f-1})^T (c_f - c_{f-1}))_x <= length_max
    width_min <= s (R(yaw_{f-1})^T (c_f - c_{f-1}))_y <= width_max,   s = +1 left, -1 right

so that a left foot stays left of the right one (``width_min > 0``: no leg crossing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SpecError
from ..model.walk import Footprint, Walk


@dataclass(frozen=True)
class Region:
    """The kinematic region of a footprint in the frame of the one it follows [m]."""

    length_min: float
    length_max: float
    width_min: float
    width_max: float

    @classmethod
    def of(cls, mpc) -> Region:
        """The region of an `MPCSection` (its ``step_*`` keys)."""
        return cls(mpc.step_length_min, mpc.step_length_max, mpc.step_width_min,
                   mpc.step_width_max)

    def rows(self, follows: Footprint, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a (2, 2), lo (2,), hi (2,)): lo <= a (c_f - c_{f-1}) <= hi for a footprint of
        `side` that follows the footprint `follows`."""
        if side == "left":
            ylo, yhi = self.width_min, self.width_max
        else:
            ylo, yhi = -self.width_max, -self.width_min
        return (follows.rotation().T, np.array([self.length_min, ylo]),
                np.array([self.length_max, yhi]))

    def contains(self, follows: Footprint, f: Footprint, tol: float = 1e-9) -> bool:
        a, lo, hi = self.rows(follows, f.side)
        v = a @ (f.center - follows.center)
        return bool(np.all(v >= lo - tol) and np.all(v <= hi + tol))


def _pair(values: dict, source, lo_key: str, hi_key: str) -> None:
    if values[lo_key] > values[hi_key]:
        raise SpecError(source, lo_key, f"at most {hi_key} = {values[hi_key]}", values[lo_key])


def check_crossing(walk: Walk, source, key: str = "walk.footprints") -> None:
    """Refuse a walk whose legs cross: each footprint lies on its own side of the one before
    (in that foot's frame)."""
    fp = walk.footprints
    for i in range(1, len(fp)):
        y = (fp[i - 1].rotation().T @ (fp[i].center - fp[i - 1].center))[1]
        if (y <= 0) if fp[i].side == "left" else (y >= 0):
            raise SpecError(source, f"{key}[{i}]", f"a {fp[i].side} footprint on the "
                            f"{fp[i].side} side of footprint {i - 1} (the legs would cross)",
                            [fp[i].x, fp[i].y, fp[i].yaw])


#: the options of ``mpc.nlp_solver = "gauss_newton"`` (``mpc.nlp_options`` may set them):
#: name -> (default, low, high, integer). max_iter: Gauss-Newton QPs a tick (1: a real-time
#: iteration; more iterate towards the NLP's optimum); step_max: the largest touchdown change
#: of one QP [s]; tol: the iteration stops when no variable moved by more than this.
GN_OPTIONS = {"max_iter": (1, 1, 1000, True), "step_max": (0.1, 1e-6, 5.0, False),
              "tol": (1e-10, 0.0, 1.0, False)}

def gn_options(options: dict | None) -> dict:
    """The Gauss-Newton options, ``options`` (``mpc.nlp_options``) over the defaults; a
    ValueError naming the key for an unknown or out-of-range one."""
    out = {k: v[0] for k, v in GN_OPTIONS.items()}
    for key, v in (options or {}).items():
        if key not in GN_OPTIONS:
            raise ValueError(key, f"one of {', '.join(GN_OPTIONS)} (gauss_newton)")
        _, lo, hi, integer = GN_OPTIONS[key]
        num = isinstance(v, int) if integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not num or not lo <= v <= hi:
            kind = "an integer" if integer else "a number"
            raise ValueError(key, f"{kind} in [{lo}, {hi}] (gauss_newton)")
        out[key] = v
    return out


def check_adapt(values: dict, walk: Walk, source) -> None:
    """The ``mpc.adapt*`` keys of a design against its walk (SpecError naming the key)."""
    mode = values["mpc.adapt"]
    if mode == "none":
        return
    if values["mpc.backend"] == "c" and mode == "location_timing" and \
            values["mpc.nlp_solver"] != "gauss_newton":
        raise SpecError(source, "mpc.backend", "auto or python with mpc.adapt = "
                        f"location_timing and mpc.nlp_solver = {values['mpc.nlp_solver']!r} "
                        "(the compiled step runs the Gauss-Newton QPs only)", "c")
    n, K = walk.n_steps, values["mpc.adapt_steps"]
    if not 1 <= K <= n:
        raise SpecError(source, "mpc.adapt_steps", f"an integer in [1, {n}] (the walk has "
                        f"{n} footprints that can adapt)", K)
    w = values["mpc.adapt_weight"]
    ws = w if isinstance(w, list) else [w]
    if (isinstance(w, list) and len(w) != K) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and 0 <= x <= 1e9
            for x in ws):
        raise SpecError(source, "mpc.adapt_weight", f"a number in [0, 1e9] [1/m^2] or a list "
                        f"of {K} of them (mpc.adapt_steps)", w)
    if not isinstance(values["mpc.nlp_options"], dict):
        raise SpecError(source, "mpc.nlp_options", "a table", values["mpc.nlp_options"])
    _pair(values, source, "mpc.step_length_min", "mpc.step_length_max")
    _pair(values, source, "mpc.step_width_min", "mpc.step_width_max")
    _pair(values, source, "mpc.t_ss_min", "mpc.t_ss_max")
    region = Region(values["mpc.step_length_min"], values["mpc.step_length_max"],
                    values["mpc.step_width_min"], values["mpc.step_width_max"])
    fp = walk.footprints
    for f in range(2, len(fp)):
        if not region.contains(fp[f - 1], fp[f]):
            v = fp[f - 1].rotation().T @ (fp[f].center - fp[f - 1].center)
            raise SpecError(source, "mpc.step_length_min", "a kinematic region (mpc.step_*) "
                            f"that contains the nominal footprint {f}, at ({v[0]:.3f}, "
                            f"{v[1]:.3f}) m in the frame of footprint {f - 1}",
                            f"[{region.length_min}, {region.length_max}] x "
                            f"[{region.width_min}, {region.width_max}]")
    if mode == "location_timing":
        if values["mpc.nlp_solver"] == "gauss_newton":
            try:
                gn_options(values["mpc.nlp_options"])
            except ValueError as e:
                key, expected = e.args
                raise SpecError(source, f"mpc.nlp_options.{key}", expected,
                                values["mpc.nlp_options"][key]) from None
        lo, hi = values["mpc.t_ss_min"], values["mpc.t_ss_max"]
        if not lo <= values["walk.t_ss"] <= hi:
            raise SpecError(source, "mpc.t_ss_min", f"single-support bounds [t_ss_min, "
                            f"t_ss_max] that contain walk.t_ss = {values['walk.t_ss']} s",
                            f"[{lo}, {hi}]")
