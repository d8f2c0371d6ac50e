"""Move blocking of the ZMP: the MPC's ZMP is piecewise linear over blocks of the gait's
clock instead of free at every sample.

The paper's inputs are N ZMP velocities, one per sample δ. We keep the model (4), the
cost (5) and every constraint at the same δ, but hold the ZMP velocity constant over
blocks of `b` samples: the decision variables are the ZMP positions at K ≈ N / b knots,
and the ZMP at any sample is the linear interpolation between the knots around it (the
current ZMP z₀ is the knot at sample 0). With b = 1 this is exactly the paper's problem.

Why: OSQP refactorises its KKT matrix every tick (the support feet's orientations enter
the constraint values), and that factorisation, cubic in the number of ZMP variables,
was most of the solve. Five times fewer ZMP variables make it many times cheaper.

The knots sit on a grid anchored to the gait's phase boundaries (every block length
divides the single and double support durations, see `MpcParams.validate`), so each
support phase begins and ends on knots. Between two knots the ZMP is linear, and so is
the centre of the support box (it is still, or moves linearly in double support), so
the ZMP constraint (6) imposed at the knots holds at every sample between them: the
balance constraints go from 2N rows to 2K. The knots are the grid points inside the
horizon and its end, sample N, where the stability constraint (7) reads the ZMP; so that
K is the same whatever the grid's position (OSQP's pattern is fixed), the last block is
split in two when the grid leaves one knot short.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_agent.timeline import GaitWindow


@dataclass(frozen=True)
class KnotPhase:
    """Knots for one position of the block grid relative to now. Per sample i = 1..N:
    z_i = interp[i] @ z_knots + hold[i] · z₀ and ż_i = diff[i] @ z_knots − start[i] · z₀."""

    first: int  # sample index of the first knot, 1..b
    samples: np.ndarray  # (K,) sample index (1..N) of every knot
    times: np.ndarray  # (K,) s from now
    interp: np.ndarray  # (N, K)
    hold: np.ndarray  # (N,)
    diff: np.ndarray  # (N, K)
    start: np.ndarray  # (N,)


class ZmpKnots:
    """The K knots and their interpolation, precomputed for each of the b grid phases."""

    def __init__(self, n_samples: int, block_samples: int, delta: float) -> None:
        if n_samples < 1 or block_samples < 1:
            raise ValueError("ZmpKnots: need at least one sample and a block of at least one")
        self.n, self.block, self.delta = n_samples, block_samples, delta
        self.count = len(self._grid(1)) + 1
        self._phases = {first: self._build(first) for first in range(1, block_samples + 1)}

    def phase(self, window: GaitWindow) -> KnotPhase:
        """The knots for this tick: on the grid through the current slot's start."""
        elapsed = int(round(-window.segments[0].start / self.delta))
        return self._phases[self.block - elapsed % self.block]

    def phase_at(self, first: int) -> KnotPhase:
        return self._phases[first]

    def phases(self) -> list[KnotPhase]:
        """Every grid phase's knots, first = 1..b."""
        return list(self._phases.values())

    def _grid(self, first: int) -> list[int]:
        return list(range(first, self.n, self.block))

    def _build(self, first: int) -> KnotPhase:
        n, k = self.n, self.count
        knots = self._grid(first) + [n]
        if len(knots) < k:  # one short: split the last block (inside one phase: no boundary)
            knots.insert(-1, (knots[-2] + n) // 2 if len(knots) >= 2 else max(1, n // 2))
        samples = np.array(knots, dtype=int)
        if len(samples) != k or np.any(np.diff(samples) <= 0) or samples[0] < 1:
            raise AssertionError(f"ZmpKnots: bad knots {samples} for N={n}, b={self.block}")
        nodes = np.concatenate([[0], samples])  # sample 0 is the current ZMP
        interp = np.zeros((n, k))
        hold = np.zeros(n)
        for i in range(1, n + 1):
            right = int(np.searchsorted(nodes, i, side="left"))  # first node at or after i
            left = right - 1
            weight = (i - nodes[left]) / (nodes[right] - nodes[left])
            interp[i - 1, right - 1] += weight
            if left == 0:
                hold[i - 1] += 1.0 - weight
            else:
                interp[i - 1, left - 1] += 1.0 - weight
        differences = (np.eye(n) - np.eye(n, k=-1)) / self.delta
        first_sample = np.zeros(n)
        first_sample[0] = 1.0 / self.delta
        return KnotPhase(
            first=first, samples=samples, times=samples * self.delta, interp=interp, hold=hold,
            diff=differences @ interp, start=first_sample - differences @ hold,
        )
