"""The motion model (4): a linear inverted pendulum with a dynamic extension.

Per axis the state is (CoM position, CoM velocity, ZMP position) and the input the ZMP
velocity, held constant over each sampling interval δ. The discretisation is exact:
with u constant, z(t) = z0 + u·t and c(t) = z(t) + (c0 − z0)·cosh(ηt) + (ċ0 − u)·sinh(ηt)/η.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def discrete_lip(eta: float, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) with s⁺ = A·s + B·u for s = (c, ċ, z), exact over one interval δ."""
    ch, sh = math.cosh(eta * delta), math.sinh(eta * delta)
    a = np.array(
        [
            [ch, sh / eta, 1.0 - ch],
            [eta * sh, ch, -eta * sh],
            [0.0, 0.0, 1.0],
        ]
    )
    b = np.array([delta - sh / eta, 1.0 - ch, delta])
    return a, b


@dataclass
class LipState:
    """Planar LIP state; each field is a 2-vector (x, y)."""

    com: np.ndarray
    com_velocity: np.ndarray
    zmp: np.ndarray

    @classmethod
    def at_rest(cls, xy: np.ndarray) -> LipState:
        xy = np.asarray(xy, dtype=float)
        return cls(xy.copy(), np.zeros(2), xy.copy())

    def axis(self, a: int) -> np.ndarray:
        return np.array([self.com[a], self.com_velocity[a], self.zmp[a]])

    def columns(self) -> np.ndarray:
        """(3, 2): the state of each axis as a column."""
        return np.array([self.com, self.com_velocity, self.zmp])

    def divergent_component(self, eta: float) -> np.ndarray:
        """x_u = c + ċ/η, the unstable mode the stability constraint (7) keeps bounded."""
        return self.com + self.com_velocity / eta

    def step(self, zmp_velocity: np.ndarray, a_mat: np.ndarray, b_vec: np.ndarray) -> LipState:
        new = [a_mat @ self.axis(k) + b_vec * zmp_velocity[k] for k in range(2)]
        return LipState(
            np.array([new[0][0], new[1][0]]),
            np.array([new[0][1], new[1][1]]),
            np.array([new[0][2], new[1][2]]),
        )


@dataclass(frozen=True)
class Prediction:
    """States over the horizon as linear functions of the initial state and the inputs:
    component k of s_i (k = 0 CoM, 1 CoM velocity, 2 ZMP) is
    from_state[k] @ s_0 + from_inputs[k] @ u, for i = 1..N (one axis)."""

    from_state: np.ndarray  # (3, N, 3)
    from_inputs: np.ndarray  # (3, N, N), lower triangular

    @classmethod
    def build(cls, a: np.ndarray, b: np.ndarray, n: int) -> Prediction:
        from_state = np.zeros((3, n, 3))
        from_inputs = np.zeros((3, n, n))
        powers = [np.eye(3)]
        for _ in range(n):
            powers.append(a @ powers[-1])
        for i in range(n):
            from_state[:, i, :] = powers[i + 1]
            for l in range(i + 1):
                from_inputs[:, i, l] = powers[i - l] @ b
        return cls(from_state, from_inputs)
