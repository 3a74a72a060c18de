"""CoM observer (Sec. IV-A, eqs. 23-24).

The CoM acceleration is estimated from the CoM wrench the WBC's QP distributed, ``xddot_est = w_c / m + g_0``
(the paper divides the wrench by the mass; adding gravity makes it the acceleration in the world frame). The
velocity and position estimates integrate it with corrections toward the measurements:

    xdot_est(t) = xdot_est(t-T) + T (xddot_est + K_d (xdot_meas - xdot_est(t-T)))     (23)
    x_est(t)    = x_est(t-T)    + T (xdot_est(t) + K_p (x_meas - x_est(t-T)))        (24)

with K_d = 25 1/s and K_p = 10 1/s (the paper's values). An error decays like exp(-K t) for each, down to the
one-period bias of these formulas (they compare the measurement at t with the estimate at t - T): T |xddot| on
the velocity and about T |xdot| on the position, i.e. 5 mm/s and 0.4 mm during a 5 m/s^2, 0.4 m/s push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from upright.jit import kernel
from upright.physics import GRAVITY
from upright.records import record

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])


@dataclass(frozen=True)
class ObserverConfig:
    """Gains of (23) and (24) (1/s)."""

    velocity_gain: float = 25.0
    position_gain: float = 10.0


@dataclass(frozen=True)
class CoMEstimate:
    """Estimated CoM position (m), velocity (m/s) and acceleration (m/s^2), world frame."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class CoMObserver:
    """Integrates (23)-(24) at the control period ``dt``."""

    def __init__(self, mass: float, dt: float, config: ObserverConfig | None = None) -> None:
        self.mass = mass
        self.dt = dt
        self.config = config or ObserverConfig()
        self._x: np.ndarray | None = None
        self._xd = np.zeros(3)

    def reset(self, position: np.ndarray, velocity: np.ndarray) -> None:
        self._x = np.array(position, dtype=float)
        self._xd = np.array(velocity, dtype=float)

    def update(self, com_force: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> CoMEstimate:
        """One step with the CoM force (N, on the robot) that the QP distributed on the previous tick, the one
        that acted over the last period, and the CoM position and velocity measured now."""
        if self._x is None:
            self.reset(position, velocity)
        assert self._x is not None
        c = self.config
        x, xd, acc = np.empty(3), np.empty(3), np.empty(3)
        _step(
            self._x, self._xd, np.asarray(com_force, dtype=float), np.asarray(position, dtype=float),
            np.asarray(velocity, dtype=float), self.mass, self.dt, c.velocity_gain, c.position_gain, x, xd, acc,
        )  # fmt: skip
        self._x, self._xd = x, xd  # replaced every tick, never changed in place: the estimate may hold them
        return record(CoMEstimate, position=x, velocity=xd, acceleration=acc)


@kernel
def _step(
    x: np.ndarray,
    xd: np.ndarray,
    force: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    mass: float,
    dt: float,
    velocity_gain: float,
    position_gain: float,
    new_x: np.ndarray,
    new_xd: np.ndarray,
    acc: np.ndarray,
) -> None:
    """(23) and (24): the new position and velocity estimates and the acceleration estimate, written into
    ``new_x``, ``new_xd`` and ``acc``."""
    for i in range(3):
        acc[i] = force[i] / mass - (GRAVITY if i == 2 else 0.0)
        new_xd[i] = xd[i] + dt * (acc[i] + velocity_gain * (velocity[i] - xd[i]))  # (23)
        new_x[i] = x[i] + dt * (new_xd[i] + position_gain * (position[i] - x[i]))  # (24)
