"""The support region's centre over the horizon and beyond, as affine functions of the
footstep variables.

Every footstep the timeline names is affine in the M footstep variables: the previous
and current support feet are constants, footstep j (1..M) is variable j, and preview
footsteps beyond M are footstep M plus nominal displacements. The centre of the ZMP box
at any time is a blend of two footsteps (see `timeline`), so it is affine too; that is
what keeps the ZMP constraint (6) and the anticipative tail of (7) linear.

Footstep j is row j + 1 of the tables (row 0 is the previous support foot, j = −1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robot_agent.timeline import GaitWindow

_BOUNDARY_SLACK = 1e-9  # s


def nominal_displacement(theta_prev: float, side_sign: float, forward: float, step_width: float) -> np.ndarray:
    """A step of `forward` metres along the previous foot's heading, `step_width` apart."""
    c, s = math.cos(theta_prev), math.sin(theta_prev)
    return np.array([c * forward - s * side_sign * step_width, s * forward + c * side_sign * step_width])


@dataclass(frozen=True)
class Regions:
    """The ZMP box at sample times: centre = coef @ F + const, orientation, and how much
    wider than the nominal box it is (half extents in the box frame)."""

    coef: np.ndarray  # (T, M)
    const: np.ndarray  # (T, 2)
    theta: np.ndarray  # (T,)
    widen: np.ndarray  # (T, 2)


@dataclass(frozen=True)
class SupportPlan:
    # Footsteps −1..K as rows of one table, [coef (M) | const (2) | theta], so that a blend
    # of two footsteps is one row operation; coef, const and theta are views of it.
    table: np.ndarray  # (K + 2, M + 3)
    nominal: np.ndarray  # (M, 2): nominal positions of footsteps 1..M (regularisation target)
    # The timeline's segments as columns, built by `plan_support` in one pass: rows 0-5
    # start, end, a, b (table rows), α0, α1; rows 6-8 what `regions` evaluates besides the
    # start: 1/duration (0 for a segment that never ends: α holds), α at its start, α1 − α0
    # (0 when α holds); row 9 whether α has not settled on the new foot (both feet loaded).
    segments: np.ndarray  # (10, S)
    segment_rows: np.ndarray = field(init=False)  # (2, S) int: rows 2 and 3 (a, b) as indices

    def __post_init__(self) -> None:
        object.__setattr__(self, "segment_rows", self.segments[2:4].astype(np.int64))

    @property
    def m(self) -> int:
        return self.table.shape[1] - 3

    @property
    def coef(self) -> np.ndarray:  # (K + 2, M)
        return self.table[:, : self.m]

    @property
    def const(self) -> np.ndarray:  # (K + 2, 2)
        return self.table[:, self.m: self.m + 2]

    @property
    def theta(self) -> np.ndarray:  # (K + 2,)
        return self.table[:, -1]

    @property
    def seg_end(self) -> np.ndarray:
        return self.segments[1]

    def regions(self, times: np.ndarray, entering: bool = False) -> Regions:
        """The ZMP box at each time (s from now); at a phase boundary the box of the phase
        ending there, or with `entering` the one beginning there.

        While both feet already stand on the floor (the current double support, or
        standing) the box spans from one foot's centre to the other's: the support
        polygon is then the hull of both soles, and the ZMP may use all of it. Without
        this a standing start is infeasible: to move the CoM over one foot the ZMP must
        first swing towards the other. Double supports between footsteps still to be
        placed keep the nominal box with a moving centre, which stays linear."""
        # Boundaries are sums of sample times: compare them with a rounding slack.
        lookup = times + _BOUNDARY_SLACK if entering else times - _BOUNDARY_SLACK
        k = np.minimum(np.searchsorted(self.seg_end, lookup, side="left"), self.segments.shape[1] - 1)
        start, ramp, a0, slope, settling = self.segments[[0, 6, 7, 8, 9]][:, k]
        ra, rb = self.segment_rows[:, k]
        alpha = a0 + slope * np.minimum(np.maximum((times - start) * ramp, 0.0), 1.0)
        row_a = self.table[ra]
        blended = row_a + alpha[:, None] * (self.table[rb] - row_a)
        m = self.m
        coef, const, theta = blended[:, :m], blended[:, m: m + 2], blended[:, -1]
        both_down = (rb == 1) & (settling > 0.0)
        widen = np.zeros((len(times), 2))
        if both_down.any():
            prev, support = self.const[0], self.const[1]
            mid_theta = 0.5 * (self.theta[0] + self.theta[1])
            c, s_ = math.cos(mid_theta), math.sin(mid_theta)
            gap = 0.5 * np.abs(np.array([[c, s_], [-s_, c]]) @ (support - prev))
            coef[both_down] = 0.0
            const[both_down] = 0.5 * (prev + support)
            theta[both_down] = mid_theta
            widen[both_down] = gap
        return Regions(coef, const, theta, widen)

    def tail_integral(self, t0: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
        """∫_{t0}^{∞} e^{−ηt} ċ(t) dt of the centre c(t), as (coef (M,), const (2,)):
        only double supports move the centre."""
        coef = np.zeros(self.coef.shape[1])
        const = np.zeros(2)
        for start, end, a, b, a0, a1 in self.segments[:6].T:
            if not math.isfinite(end) or end <= t0 or a0 == a1:
                continue
            a, b = int(a), int(b)
            s0 = max(start, t0)
            weight = (a1 - a0) / (end - start) * (math.exp(-eta * s0) - math.exp(-eta * end)) / eta
            coef += weight * (self.coef[b] - self.coef[a])
            const += weight * (self.const[b] - self.const[a])
        return coef, const


def plan_support(
    window: GaitWindow,
    thetas: np.ndarray,
    n_variables: int,
    forward_step: float,
    step_width: float,
    turn_per_step: float,
) -> SupportPlan:
    """Affine footsteps for the window. `thetas` orient footsteps 1..M; preview footsteps
    keep turning by `turn_per_step`; `forward_step` is the nominal advance per step
    (zero for the final footstep, which lands beside the previous one)."""
    m, k = n_variables, len(window.sides)
    table = np.zeros((k + 2, m + 3))
    coef, const, theta = table[:, :m], table[:, m: m + 2], table[:, -1]
    const[0], theta[0] = window.previous.xy, window.previous.theta
    const[1], theta[1] = window.support.xy, window.support.theta
    nominal = np.zeros((m, 2))
    previous_nominal = window.support.xy
    for j in range(1, k + 1):
        side_sign = 1.0 if window.sides[j - 1] == "left" else -1.0
        theta[j + 1] = float(thetas[j - 1]) if j <= m else theta[j] + turn_per_step
        final = window.final_index is not None and j >= window.final_index
        step = nominal_displacement(theta[j], side_sign, 0.0 if final else forward_step, step_width)
        if j <= m:
            coef[j + 1, j - 1] = 1.0
            previous_nominal = nominal[j - 1] = previous_nominal + step
        else:
            coef[j + 1] = coef[j]
            const[j + 1] = const[j] + step
    return SupportPlan(table, nominal, _segment_table(window))


def _segment_table(window: GaitWindow) -> np.ndarray:
    columns = []
    for seg in window.segments:
        ends = math.isfinite(seg.end)
        ramps = ends and seg.end > seg.start
        columns.append((
            seg.start, seg.end, seg.a + 1, seg.b + 1, seg.alpha0, seg.alpha1,
            1.0 / (seg.end - seg.start) if ramps else 0.0, seg.alpha0 if ends else seg.alpha1,
            seg.alpha1 - seg.alpha0 if ramps else 0.0, 0.0 if seg.alpha0 == 1.0 and seg.alpha1 == 1.0 else 1.0,
        ))
    return np.array(columns).T
