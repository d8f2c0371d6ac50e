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
from dataclasses import dataclass

import numpy as np

from robot_agent.timeline import GaitWindow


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
    coef: np.ndarray  # (K + 2, M): footsteps −1..K
    const: np.ndarray  # (K + 2, 2)
    theta: np.ndarray  # (K + 2,)
    nominal: np.ndarray  # (M, 2): nominal positions of footsteps 1..M (regularisation target)
    seg_start: np.ndarray
    seg_end: np.ndarray
    seg_a: np.ndarray  # table rows
    seg_b: np.ndarray
    seg_alpha0: np.ndarray
    seg_alpha1: np.ndarray

    def regions(self, times: np.ndarray) -> Regions:
        """The ZMP box at each time (s from now).

        While both feet already stand on the floor (the current double support, or
        standing) the box spans from one foot's centre to the other's: the support
        polygon is then the hull of both soles, and the ZMP may use all of it. Without
        this a standing start is infeasible: to move the CoM over one foot the ZMP must
        first swing towards the other. Double supports between footsteps still to be
        placed keep the nominal box with a moving centre, which stays linear."""
        k = np.minimum(np.searchsorted(self.seg_end, times, side="left"), len(self.seg_end) - 1)
        start, end = self.seg_start[k], self.seg_end[k]
        a0, a1 = self.seg_alpha0[k], self.seg_alpha1[k]
        span = np.where(np.isfinite(end) & (end > start), end - start, 1.0)
        s = np.clip((times - start) / span, 0.0, 1.0)
        alpha = np.where(np.isfinite(end), a0 + (a1 - a0) * s, a1)
        ra, rb = self.seg_a[k], self.seg_b[k]
        coef = (1 - alpha)[:, None] * self.coef[ra] + alpha[:, None] * self.coef[rb]
        const = (1 - alpha)[:, None] * self.const[ra] + alpha[:, None] * self.const[rb]
        theta = (1 - alpha) * self.theta[ra] + alpha * self.theta[rb]
        both_down = (rb == 1) & ~((a0 == 1.0) & (a1 == 1.0))
        widen = np.zeros((len(times), 2))
        if np.any(both_down):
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
        for start, end, a, b, a0, a1 in zip(self.seg_start, self.seg_end, self.seg_a, self.seg_b, self.seg_alpha0, self.seg_alpha1):
            if not math.isfinite(end) or end <= t0 or a0 == a1:
                continue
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
    coef = np.zeros((k + 2, m))
    const = np.zeros((k + 2, 2))
    theta = np.zeros(k + 2)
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
    segs = window.segments
    return SupportPlan(
        coef, const, theta, nominal,
        np.array([s.start for s in segs]), np.array([s.end for s in segs]),
        np.array([s.a + 1 for s in segs]), np.array([s.b + 1 for s in segs]),
        np.array([s.alpha0 for s in segs]), np.array([s.alpha1 for s in segs]),
    )
