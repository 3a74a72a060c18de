"""A baseline that holds a posture on both feet: torque-level gravity compensation plus joint PD.

This is not the paper's controller; it is the simplest honest torque controller that keeps Talos standing,
used by the foundation demo and as the reference "no strategy" baseline.

Gravity compensation with contacts. At rest eq. (1) reads ``h(q) = S^T tau + J_f^T f`` with ``J_f`` the
stacked 6D sole Jacobians. The six base rows ``h_b = J_{f,b}^T f`` fix the sole wrenches up to the internal
wrench between the feet; the least-norm solution ``f = (J_{f,b}^T)^+ h_b`` is taken, and the joint rows give

    tau = h_q - J_{f,q}^T f + K_p (q_ref - q) - K_d qdot,

clipped to the effort limits. Gains are per joint, proportional to its effort limit (stiff legs, soft wrists).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from upright.model import ModelTerms, RobotModel


@dataclass(frozen=True)
class HoldGains:
    """Joint PD gains as multiples of each joint's effort limit.

    Attributes:
        stiffness_per_effort: K_p,i = this x effort limit_i (1/rad), e.g. 10 -> 1600 N m/rad on a 160 N m hip.
        damping_per_effort: K_d,i = this x effort limit_i (s/rad).
    """

    stiffness_per_effort: float = 10.0
    damping_per_effort: float = 0.3


@dataclass(frozen=True)
class HoldCommand:
    """One tick of the hold controller: torques (N m), their ratio to the limits, and the sole wrenches
    (N, N m; world-aligned at each sole frame) assumed by the gravity compensation."""

    tau: np.ndarray
    torque_ratio: np.ndarray
    sole_wrenches: dict[str, np.ndarray]


class HoldController:
    """Holds ``q_ref`` on both feet (see the module docstring)."""

    def __init__(self, robot: RobotModel, q_ref: np.ndarray, gains: HoldGains | None = None) -> None:
        self.robot = robot
        self.q_ref = np.asarray(q_ref, dtype=float).copy()
        g = gains or HoldGains()
        self.kp = g.stiffness_per_effort * robot.effort_limit
        self.kd = g.damping_per_effort * robot.effort_limit
        self.soles = tuple(s.name for s in robot.spec.soles)

    def command(self, terms: ModelTerms, t: float = 0.0) -> HoldCommand:
        jac = np.vstack([terms.contacts[name].jacobian for name in self.soles])  # 12 x nv
        h = terms.nonlinear
        f = np.linalg.lstsq(jac[:, :6].T, h[:6], rcond=None)[0]
        tau = h[6:] - jac[:, 6:].T @ f
        tau += self.kp * (self.q_ref[7:] - terms.q[7:]) - self.kd * terms.v[6:]
        limit = self.robot.effort_limit
        tau = np.clip(tau, -limit, limit)
        return HoldCommand(
            tau=tau,
            torque_ratio=np.abs(tau) / limit,
            sole_wrenches={name: f[6 * i : 6 * i + 6] for i, name in enumerate(self.soles)},
        )
