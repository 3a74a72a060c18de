"""Balance with the passivity-based WBC: the standard contact set of a robot, and a controller that tracks a
time-varying reference and releases contacts on schedule."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from upright.control.contacts import Contact, ContactConfig, PointContact, SurfaceContact, SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcReference, WbcResult
from upright.model import ModelTerms, RobotModel
from upright.robots.spec import SoleSpec


def foot_contacts(robot: RobotModel, friction: float, config: SurfaceContactConfig | None = None) -> list[Contact]:
    """Both soles as surface contacts on a floor of Coulomb friction ``friction``."""
    return [SurfaceContact(sole.name, sole, friction, config) for sole in robot.spec.soles]


def hand_contacts(
    robot: RobotModel, normal: np.ndarray, friction: float, config: ContactConfig | None = None
) -> list[Contact]:
    """Both hands as point contacts on a surface with outward normal ``normal`` (world frame)."""
    return [PointContact(hand.name, normal, friction, config) for hand in robot.spec.hands]


def seat_contacts(
    robot: RobotModel,
    friction: float,
    config: SurfaceContactConfig | None = None,
    surfaces: Sequence[SoleSpec] | None = None,
) -> list[Contact]:
    """The robot's seat surfaces (`RobotSpec.seat`, e.g. the backs of the thighs) as surface contacts; or
    ``surfaces``, the same frames with their rectangles cut to where they lie on the seat."""
    seats = robot.spec.seat if surfaces is None else surfaces
    return [SurfaceContact(seat.name, seat, friction, config) for seat in seats]


@dataclass(frozen=True)
class TickSummary:
    """The few numbers of one WBC tick that tests and logs read."""

    t: float
    status: str
    max_violation: float
    max_torque_ratio: float
    tau_clipped: float
    active_contacts: tuple[str, ...]
    desired_wrench: np.ndarray
    com_wrench: np.ndarray


class BalanceController:
    """Runs a `PassivityWbc` on ``reference(t)``; releases contact ``name`` at ``releases[name]`` (s), each over
    ``release_time`` (s)."""

    def __init__(
        self,
        wbc: PassivityWbc,
        reference: Callable[[float], WbcReference],
        releases: Mapping[str, float] | None = None,
        release_time: float = 0.2,
    ) -> None:
        self.wbc = wbc
        self.reference = reference
        self.pending = dict(releases or {})
        self.release_time = release_time
        self.history: list[TickSummary] = []

    def command(self, terms: ModelTerms, t: float) -> WbcResult:
        for name, when in list(self.pending.items()):
            if t >= when - 1e-12:
                self.wbc.release(name, t, self.release_time)
                del self.pending[name]
        result = self.wbc.command(terms, self.reference(t), t)
        self.history.append(
            TickSummary(
                t,
                result.qp.status.value,
                result.qp.max_violation,
                float(result.torque_ratio.max()),
                result.tau_clipped,
                result.active_contacts,
                result.desired_wrench,
                result.qp.com_wrench,
            )
        )
        return result


def quintic(t: float, t0: float, duration: float) -> tuple[float, float, float]:
    """s(t), s'(t), s''(t) of the quintic 0 -> 1 over [t0, t0 + duration] with zero end velocity and
    acceleration; 0 before, 1 after."""
    if duration <= 0.0 or t >= t0 + duration:
        return 1.0, 0.0, 0.0
    if t <= t0:
        return 0.0, 0.0, 0.0
    x = (t - t0) / duration
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2 / duration
    dds = 60 * x * (1 - x) * (1 - 2 * x) / duration**2
    return s, ds, dds
