"""Gait timeline: which foot supports, when footsteps land and are committed, how a walk
starts from standing and how it stops.

The walk is a sequence of slots, one per footstep. Slot j begins when footstep j touches
down: a double support in which the centre of the support region moves from footstep j−1
towards footstep j, then a single support on footstep j while the other foot swings to
footstep j+1. The centre is lerp(f[j−1], f[j], α) with α ramping from α0 to α1 over the
double support and holding at α1 afterwards, which covers the three cases with one rule:

- walking:  α 0 → 1 (the ZMP goes to the new foot, then stays under it);
- starting: from standing (α = ½, between the feet) 0.5 → 1 over a longer first shift;
- stopping: the final footstep lands beside the other foot and α goes 0 → ½, then holds
  for ever: the robot stands again, the ZMP between its feet.

Footstep indices are relative to now: 0 is the current support foot, −1 the previous one
(the foot that swings next, or the other standing foot), 1..M the footsteps the MPC
places, beyond them preview footsteps for the anticipative tail.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robot_agent.params import MpcParams

Side = Literal["left", "right"]


def other_side(side: Side) -> Side:
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Footstep:
    """A foot placement on the floor: the point below the ankle, and the foot's yaw."""

    x: float
    y: float
    theta: float
    side: Side

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Slot:
    ds_ticks: int
    ss_ticks: int | None  # None: the slot lasts for ever (standing)
    alpha0: float
    alpha1: float

    @property
    def ticks(self) -> float:
        return math.inf if self.ss_ticks is None else self.ds_ticks + self.ss_ticks


STAND = Slot(ds_ticks=0, ss_ticks=None, alpha0=0.5, alpha1=0.5)


@dataclass(frozen=True)
class Segment:
    """Over [start, end] (s from now) the support centre is lerp(f[a], f[b], α), α linear."""

    start: float
    end: float
    a: int
    b: int
    alpha0: float
    alpha1: float

    def alpha(self, t: float) -> float:
        if not math.isfinite(self.end) or self.end <= self.start:
            return self.alpha1
        s = min(max((t - self.start) / (self.end - self.start), 0.0), 1.0)
        return self.alpha0 + (self.alpha1 - self.alpha0) * s


@dataclass(frozen=True)
class GaitWindow:
    """What the MPC needs of the timeline at one tick."""

    previous: Footstep
    support: Footstep
    sides: tuple[Side, ...]  # footsteps 1..K
    landing: tuple[float, ...]  # s from now at which footsteps 1..K touch down (inf: never)
    segments: tuple[Segment, ...]  # cover [now, ∞)
    final_index: int | None  # the footstep that ends the walk, if one is scheduled
    committed: bool  # footstep 1 is frozen: the swing foot is about to land
    single_support: bool
    swing_progress: float  # 0..1 through the current single support (0 in double support)


class GaitTimeline:
    """The gait's clock, advanced once per control tick."""

    def __init__(self, params: MpcParams, left: Footstep, right: Footstep, commit_time: float = 0.03) -> None:
        if left.side != "left" or right.side != "right":
            raise ValueError("left/right: footsteps must carry their own side")
        self.p = params
        self.previous = right
        self.support = left
        self.slots: deque[Slot] = deque([STAND])
        self.elapsed = 0
        self.final_in: int | None = None  # landings until the final footstep (stopping)
        self.commit_ticks = params.ticks(commit_time)
        self._walk_requested = False
        self._first_swing: Side = "left"

    # -- requests ---------------------------------------------------------------------

    @property
    def state(self) -> Literal["standing", "walking", "stopping"]:
        if self.slots[0] is STAND:
            return "standing"
        if self.final_in is not None or self.slots[0].ss_ticks is None:
            return "stopping"
        return "walking"

    def request(self, walk: bool, first_swing: Side = "left") -> None:
        """Ask to walk or to stand; applied at the next phase boundary that allows it."""
        self._walk_requested = walk
        self._first_swing = first_swing
        state = self.state
        if walk and state == "standing":
            self._start()
        elif walk and self.final_in is not None:
            self.final_in = None  # resume: the final footstep has not landed yet
        elif not walk and state == "walking":
            self.final_in = 1

    def _start(self) -> None:
        if self.previous.side != self._first_swing:
            self.previous, self.support = self.support, self.previous
        p = self.p
        self.slots[0] = Slot(p.ticks(p.start_double_support), p.ticks(p.single_support), 0.5, 1.0)
        self.elapsed = 0

    # -- the horizon --------------------------------------------------------------------

    def _future_slot(self, j: int) -> Slot:
        """Slot of footstep j ≥ 1 (the final footstep's slot never ends)."""
        p = self.p
        if self.final_in is not None and j >= self.final_in:
            return Slot(p.ticks(p.double_support), None, 0.0, 0.5)
        return Slot(p.ticks(p.double_support), p.ticks(p.single_support), 0.0, 1.0)

    def window(self, n_footsteps: int) -> GaitWindow:
        """The schedule of footsteps 1..n_footsteps and of the support centre."""
        d = self.p.delta
        slot = self.slots[0]
        start = -self.elapsed * d
        segments: list[Segment] = []
        landing: list[float] = []
        j = 0
        while True:
            ds_end = start + slot.ds_ticks * d
            if slot.ds_ticks > 0:
                segments.append(Segment(start, ds_end, j - 1, j, slot.alpha0, slot.alpha1))
            ss_end = math.inf if slot.ss_ticks is None else ds_end + slot.ss_ticks * d
            segments.append(Segment(ds_end, ss_end, j - 1, j, slot.alpha1, slot.alpha1))
            if not math.isfinite(ss_end) or j == n_footsteps:
                break
            j += 1
            start = ss_end
            landing.append(start)
            slot = self._future_slot(j)
        landing += [math.inf] * (n_footsteps - len(landing))
        sides = tuple(self.support.side if k % 2 == 0 else other_side(self.support.side) for k in range(1, n_footsteps + 1))
        slot0 = self.slots[0]
        single = slot0.ss_ticks is not None and self.elapsed >= slot0.ds_ticks
        progress = (self.elapsed - slot0.ds_ticks) / slot0.ss_ticks if single else 0.0
        remaining = slot0.ticks - self.elapsed
        return GaitWindow(
            previous=self.previous,
            support=self.support,
            sides=sides,
            landing=tuple(landing),
            segments=tuple(segments),
            final_index=self.final_in,
            committed=single and remaining <= self.commit_ticks,
            single_support=single,
            swing_progress=progress,
        )

    # -- the clock ----------------------------------------------------------------------

    def advance(self, next_footstep: Footstep | None) -> Footstep | None:
        """One tick. Returns the footstep that touched down, if one did: it is
        `next_footstep` (the MPC's footstep 1), which becomes the support foot."""
        self.elapsed += 1
        slot = self.slots[0]
        if slot.ss_ticks is None:
            if slot is not STAND and self.elapsed >= slot.ds_ticks:
                self.slots[0] = STAND  # the final weight shift is over: standing
                self.elapsed = 0
                if self._walk_requested:
                    self._start()
            return None
        if self.elapsed < slot.ticks:
            return None
        if next_footstep is None or next_footstep.side != self.previous.side:
            raise ValueError("next_footstep: the swing foot must land on its own side")
        self.previous, self.support = self.support, next_footstep
        self.elapsed = 0
        landed_final = self.final_in == 1
        if self.final_in is not None:
            self.final_in = self.final_in - 1 or None
        p = self.p
        if landed_final:
            self.slots[0] = Slot(p.ticks(p.double_support), None, 0.0, 0.5)
        else:
            self.slots[0] = Slot(p.ticks(p.double_support), p.ticks(p.single_support), 0.0, 1.0)
        return next_footstep
