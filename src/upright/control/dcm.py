"""The 3D divergent component of motion (Sec. II-D, III-B, III-C; Engelsberger et al. 2015, Mesesan et al. 2018).

    xi = x_c + b xdot_c              DCM
    v  = x_c - b^2 xddot_c           VRP
    b  = sqrt(Delta z / g)           time constant, Delta z the average CoM height
    xidot = (xi - v) / b             the DCM dynamics

Coefficient alpha of (14)-(15). Let the VRP go linearly from ``v_0`` to ``v_T`` over ``T`` and the DCM end at
``xi_T``. The particular solution ``v(t) + b vdot`` plus the homogeneous ``e^{t/b}`` give, integrating backward,

    xi_0 = alpha v_0 + beta v_T + gamma xi_T,
    alpha = 1 - (b/T) (1 - e^{-T/b}),  beta = (b/T) (1 - e^{-T/b}) - e^{-T/b},  gamma = e^{-T/b},

three positive numbers that sum to one. With ``xi_T = v_T`` (a stationary end), (15) ``xi_0 = alpha v_0 +
(1 - alpha) v_T``. From it come the cutoff DCM (16), the switch condition (17) and the final height (18).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upright.jit import kernel
from upright.physics import GRAVITY


def time_constant(height: float, gravity: float = GRAVITY) -> float:
    """b = sqrt(Delta z / g) (s)."""
    if height <= 0.0:
        raise ValueError(f"the CoM height must be positive, got {height}")
    return math.sqrt(height / gravity)


def dcm(com: np.ndarray, com_velocity: np.ndarray, b: float) -> np.ndarray:
    """xi = x_c + b xdot_c."""
    return np.asarray(com) + b * np.asarray(com_velocity)


def vrp(com: np.ndarray, com_acceleration: np.ndarray, b: float) -> np.ndarray:
    """v = x_c - b^2 xddot_c."""
    return np.asarray(com) - b * b * np.asarray(com_acceleration)


def coefficients(horizon: float, b: float) -> tuple[float, float, float]:
    """(alpha, beta, gamma) of (14) for a linear VRP over ``horizon`` = T-bar (s)."""
    if horizon <= 0.0 or b <= 0.0:
        raise ValueError("the horizon and b must be positive")
    sigma = b / horizon
    e = math.exp(-horizon / b)
    alpha = 1.0 - sigma * (1.0 - e)
    return alpha, sigma * (1.0 - e) - e, e


def alpha(horizon: float, b: float) -> float:
    """alpha of (15)."""
    return coefficients(horizon, b)[0]


def cutoff_dcm(vrp_now: np.ndarray | float, vrp_final: np.ndarray | float, a: float) -> np.ndarray | float:
    """xi_cutoff = alpha v + (1 - alpha) v_f (16): the DCM from which v_f is reached in T-bar."""
    return a * np.asarray(vrp_now) + (1.0 - a) * np.asarray(vrp_final)


def switch_condition(xi_x: float, vrp_x: float, vrp_final_x: float, a: float) -> bool:
    """(17): the DCM and the final VRP lie on the same side of the cutoff DCM (x components)."""
    cut = float(cutoff_dcm(vrp_x, vrp_final_x, a))
    return (cut - xi_x) * (cut - vrp_final_x) > 0.0


def final_height(xi_z0: float, vrp_z0: float, a: float) -> float:
    """(18): z_f = v_0^z + (xi_0^z - v_0^z) / (1 - alpha)."""
    return vrp_z0 + (xi_z0 - vrp_z0) / (1.0 - a)


@dataclass(frozen=True)
class LinearVrpPlan:
    """The DCM under a VRP that goes linearly from ``v0`` to ``v_final`` in ``horizon`` seconds and then stays.

    ``xi(t)`` is the closed form; with ``xi0`` from (15) the DCM ends at ``v_final`` and stays there. The CoM
    that follows it (``xdot = (xi - x)/b``) is integrated by `com_step`.
    """

    xi0: float
    v0: float
    v_final: float
    horizon: float
    b: float

    def vrp(self, t: float) -> float:
        return _linear_vrp(self.v0, self.v_final, self.horizon, t)

    def xi(self, t: float) -> float:
        return _linear_vrp_dcm(self.xi0, self.v0, self.v_final, self.horizon, self.b, t)

    def com_step(self, x: float, t: float, dt: float) -> tuple[float, float, float]:
        """(x, xdot, xddot) of the CoM one step ``dt`` after (x, t): xdot = (xi - x)/b, xddot = (x - v)/b^2."""
        return _com_step(self.xi0, self.v0, self.v_final, self.horizon, self.b, x, t, dt)


@kernel
def _linear_vrp(v0: float, v_final: float, horizon: float, t: float) -> float:
    """`LinearVrpPlan.vrp`."""
    s = min(max(t / horizon, 0.0), 1.0)
    return v0 + s * (v_final - v0)


@kernel
def _linear_vrp_dcm(xi0: float, v0: float, v_final: float, horizon: float, b: float, t: float) -> float:
    """`LinearVrpPlan.xi`."""
    slope = (v_final - v0) / horizon
    if t <= horizon:
        return _linear_vrp(v0, v_final, horizon, t) + b * slope + (xi0 - v0 - b * slope) * math.exp(t / b)
    xi_t = v_final + b * slope + (xi0 - v0 - b * slope) * math.exp(horizon / b)
    return v_final + (xi_t - v_final) * math.exp((t - horizon) / b)


@kernel
def _com_step(
    xi0: float, v0: float, v_final: float, horizon: float, b: float, x: float, t: float, dt: float
) -> tuple[float, float, float]:
    """`LinearVrpPlan.com_step`, compiled."""
    xdot = (_linear_vrp_dcm(xi0, v0, v_final, horizon, b, t) - x) / b
    x_next = x + dt * xdot
    xdot_next = (_linear_vrp_dcm(xi0, v0, v_final, horizon, b, t + dt) - x_next) / b
    return x_next, xdot_next, (x_next - _linear_vrp(v0, v_final, horizon, t + dt)) / (b * b)
