"""Success, fall and the figures of one standing-up run, computed from its log alone.

**Fall**: a body other than the feet touches the environment (the hands may, until they detach; the thighs
and pelvis may sit on the seat until seat-off; each for 0.3 s more while it lets go); or the base
tilts more than 45 degrees; or the CoM drops below half the standing CoM height; or the state has NaN/Inf.

**Success**: no fall, and from a time ``settled`` <= 3.1 s to the end of the run: only the feet touch anything;
the CoM's and the DCM's horizontal positions lie inside the support polygon of the soles shrunk by x_off; base
roll and pitch <= 10 degrees; CoM height >= 0.85 x the standing CoM height; and at the end the CoM speed is
<= 0.05 m/s. ``settled`` is the earliest time from which all of that holds.

**With a push** (a disturbance from ``t_p`` to ``t_e``), the deadline for ``settled`` is the later of 3.1 s
and ``t_e + RECOVERY_TIME``: the robot has to stand still again within 2 s of the push's end, never having
fallen. A push that comes after 3.1 s must find the robot standing: all of the above (but the final speed)
from some time <= 3.1 s until ``t_p``.

**Category** of a failed run, one of `CATEGORIES`, from the first fall criterion met (`fell_forward`,
`fell_backward`, `fell_sideways`: the base tilted past 45 degrees or the CoM dropped, in the direction of the
CoM from the support polygon's centre at that tick, +x forward; `body_touched`: a body other than the feet
touched, `touched` names it; `diverged`: the state became NaN/Inf), else `never_switched` (no fall, the rising
phase never began) or `not_settled` (it switched but did not stand still upright by the deadline). A sweep adds
`diverged` and `controller_error` for runs that raise. Every verdict is judged on the simulator's true state.

**HoST's rule** (``host_success``, for comparison with HoST's evaluation, which counts a G1 trial a success when
its base rises above 0.7 m and never falls back below 0.5 m): the base rises above `HOST_RISE` of the standing
base height and, from the first tick it does, never falls below `HOST_FLOOR` of it (on G1, whose standing base
is at 0.785 m: 0.7 and 0.5 m). It knows nothing of contacts, tilt or settling: a robot that stands up and
stumbles on its knees at the base's height, or that never left its start above 0.7 m, passes it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from upright.model import tilt_from_vertical

SETTLE_DEADLINE = 3.1  # s
G1_STANDING_BASE_HEIGHT = 0.7847  # m, for HoST's thresholds as fractions of the standing base height
HOST_RISE, HOST_FLOOR = 0.7 / G1_STANDING_BASE_HEIGHT, 0.5 / G1_STANDING_BASE_HEIGHT
RECOVERY_TIME = 2.0  # s after a push's end to stand still again
MAX_TILT_STANDING = 10.0  # deg
MAX_TILT_FALL = 45.0  # deg
RELEASE_GRACE = 0.3  # s a released hand or seat surface may still touch while it lets go
CATEGORIES = (
    "fell_forward",
    "fell_backward",
    "fell_sideways",
    "body_touched",
    "never_switched",
    "not_settled",
    "diverged",
    "controller_error",
)


@dataclass(frozen=True)
class Events:
    push_start: float | None
    hand_detach_left: float | None
    hand_detach_right: float | None
    seat_off: float | None
    detach_cause: dict[str, str]
    switch: float | None
    settled: float | None


@dataclass(frozen=True)
class Metrics:
    """What metrics.json holds (see the README for each field)."""

    success: bool
    fall: bool
    failure_reason: str | None
    category: str | None
    touched: list[str]
    events: Events
    peak_com_wrench_x: float
    max_com_acc_x: float
    max_com_acc_x_measured: float
    max_com_vel_x: float
    max_torque_ratio: float
    max_foot_tilt_deg: float
    max_foot_tilt_after_push_deg: float | None
    max_base_tilt_deg: float
    max_base_tilt_time: float | None
    final_com: list[float]
    standing_com_height: float
    qp_failures: int
    sim_time: float
    wall_time: float
    host_success: bool = False

    def as_json(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class SupportPolygon:
    """Axis-aligned support polygon of the two soles (world frame, m), shrunk by ``margin``."""

    x: tuple[float, float]
    y: tuple[float, float]

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.5 * (self.x[0] + self.x[1]), 0.5 * (self.y[0] + self.y[1])])

    def contains(self, xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(xy)
        return (xy[:, 0] >= self.x[0]) & (xy[:, 0] <= self.x[1]) & (xy[:, 1] >= self.y[0]) & (xy[:, 1] <= self.y[1])


def measured_peak_acceleration(t: np.ndarray, velocity: np.ndarray, window: float = 0.02) -> float:
    """Largest |CoM acceleration| (m/s^2) of the simulated robot: the CoM velocity differentiated and averaged
    over ``window`` seconds (the QP's wrench over the mass is what the controller planned, not what happened)."""
    if len(t) < 3:
        return 0.0
    acc = np.gradient(velocity, t)
    k = max(1, int(round(window / (t[1] - t[0]))))
    smooth = np.convolve(acc, np.ones(k) / k, mode="valid")
    return float(np.max(np.abs(smooth)))


def tilt_degrees(q: np.ndarray) -> np.ndarray:
    """Base tilt (angle between the base z axis and the vertical) per row of ``q`` (deg)."""
    out = np.empty(len(q))
    for i, row in enumerate(q):
        out[i] = tilt_from_vertical(pin.Quaternion(row[6], row[3], row[4], row[5]).matrix())
    return out


def fall_direction(offset_xy: np.ndarray) -> str:
    """``fell_forward`` (+x), ``fell_backward`` or ``fell_sideways``: the larger horizontal component of the
    CoM's offset (m) from the support polygon's centre."""
    dx, dy = float(offset_xy[0]), float(offset_xy[1])
    if abs(dy) > abs(dx):
        return "fell_sideways"
    return "fell_forward" if dx >= 0.0 else "fell_backward"


def _largest_after(t: np.ndarray, values: np.ndarray, start: float) -> float:
    """The largest of ``values`` from ``start`` (s) on; 0 when the run ends before it."""
    after = values[t >= start]
    return float(np.max(after)) if after.size else 0.0


def _stood_until(t: np.ndarray, good: np.ndarray, until: float) -> bool:
    """``good`` holds from some time <= SETTLE_DEADLINE up to ``until`` (s)."""
    before = t < until
    if not before.any() or not good[before][-1]:
        return False
    bad = np.flatnonzero(~good[before])
    return bad.size == 0 or float(t[bad[-1] + 1]) <= SETTLE_DEADLINE


def evaluate(
    *,
    t: np.ndarray,
    q: np.ndarray,
    com: np.ndarray,
    com_velocity: np.ndarray,
    dcm_xy: np.ndarray,
    contact_bodies: tuple[str, ...],
    feet: set[str],
    supports: dict[str, float | None],
    support: SupportPolygon,
    standing_com_height: float,
    events: Events,
    com_wrench_x: np.ndarray,
    mass: float,
    torque_ratio: np.ndarray,
    foot_tilt_deg: np.ndarray,
    qp_failures: int,
    wall_time: float,
    diverged: str | None = None,
    push: tuple[float, float] | None = None,
    standing_base_height: float | None = None,
) -> Metrics:
    """The metrics of the module docstring. ``supports`` maps each body that may touch the environment before
    it lets go (a hand, a thigh) to the time its contact was released (s; None: never released). ``diverged``:
    why the simulation stopped after the last row (a fall of category ``diverged`` there, unless one came
    first). ``push``: (start, end) of a disturbance (s), for the deadlines of the module docstring."""
    n = len(t)
    finite = np.isfinite(q).all(axis=1) & np.isfinite(com).all(axis=1)
    tilt = tilt_degrees(np.nan_to_num(q))
    peak = int(np.argmax(tilt)) if n else 0
    touching = [set(row.split(",")) - {""} for row in contact_bodies]
    only_feet = np.array([bodies <= feet for bodies in touching])

    def allowed_bodies(k: int) -> set[str]:
        return set(feet) | {b for b, r in supports.items() if r is None or t[k] < r + RELEASE_GRACE}

    allowed_arr = np.array([bodies <= allowed_bodies(k) for k, bodies in enumerate(touching)])

    reason = None
    fall_at = None
    category = None
    touched: list[str] = []
    stopped = np.zeros(n, dtype=bool)
    if diverged is not None and n:
        stopped[-1] = True
    checks = [
        (~finite, "the state became NaN or Inf", "diverged"),
        (stopped, diverged or "", "diverged"),
        (~allowed_arr, "a body other than the feet touched the environment", "body_touched"),
        (tilt > MAX_TILT_FALL, "the base tilted more than 45 degrees", "fell"),
        (com[:, 2] < 0.5 * standing_com_height, "the CoM dropped below half the standing height", "fell"),
    ]
    for mask, why, kind in checks:
        if mask.any():
            k = int(np.argmax(mask))
            if fall_at is None or k < fall_at:
                fall_at, reason, category = k, why if mask is stopped else f"{why} at t = {t[k]:.2f} s", kind
                if kind == "body_touched":
                    touched = sorted(touching[k] - allowed_bodies(k))
                    reason += f" ({', '.join(touched)})"
    if category == "fell" and fall_at is not None:
        category = fall_direction(com[fall_at, :2] - support.centre)
    fall = fall_at is not None
    good = (
        only_feet
        & support.contains(com[:, :2])
        & support.contains(dcm_xy)
        & (tilt <= MAX_TILT_STANDING)
        & (com[:, 2] >= 0.85 * standing_com_height)
        & finite
    )
    settled = None
    if good[-1]:
        bad = np.flatnonzero(~good)
        first = 0 if bad.size == 0 else int(bad[-1]) + 1
        settled = float(t[first])
    final_speed = float(np.linalg.norm(com_velocity[-1]))
    if diverged is not None:
        settled = None
    deadline = SETTLE_DEADLINE if push is None else max(SETTLE_DEADLINE, push[1] + RECOVERY_TIME)
    stood = push is None or push[0] <= SETTLE_DEADLINE or _stood_until(t, good, push[0])
    success = not fall and stood and settled is not None and settled <= deadline and final_speed <= 0.05
    if not success and reason is None:
        if not stood:
            assert push is not None
            reason = f"it was not standing still by {SETTLE_DEADLINE} s, before the push at {push[0]:.2f} s"
        elif settled is None:
            reason = "it did not settle inside the support polygon upright"
        elif settled > deadline:
            reason = f"it settled at {settled:.2f} s, after the {deadline:.2f} s deadline"
        else:
            reason = f"the CoM still moves at {final_speed:.3f} m/s at the end"
    if not success and category is None:
        category = "never_switched" if events.switch is None else "not_settled"
    ev = Events(
        events.push_start,
        events.hand_detach_left,
        events.hand_detach_right,
        events.seat_off,
        events.detach_cause,
        events.switch,
        settled,
    )
    return Metrics(
        success=success,
        fall=fall,
        failure_reason=reason,
        category=category,
        touched=touched,
        events=ev,
        peak_com_wrench_x=float(np.max(np.abs(com_wrench_x))) if n else 0.0,
        max_com_acc_x=float(np.max(np.abs(com_wrench_x)) / mass) if n else 0.0,
        max_com_acc_x_measured=measured_peak_acceleration(t, com_velocity[:, 0]),
        max_com_vel_x=float(np.max(np.abs(com_velocity[:, 0]))) if n else 0.0,
        max_torque_ratio=float(np.max(torque_ratio)) if n else 0.0,
        max_foot_tilt_deg=float(np.max(foot_tilt_deg)) if n else 0.0,
        max_foot_tilt_after_push_deg=_largest_after(t, foot_tilt_deg, push[0]) if push is not None else None,
        max_base_tilt_deg=float(tilt[peak]) if n else 0.0,
        max_base_tilt_time=float(t[peak]) if n else None,
        final_com=[float(x) for x in com[-1]],
        standing_com_height=float(standing_com_height),
        qp_failures=int(qp_failures),
        sim_time=float(t[-1] - t[0] + (t[1] - t[0] if n > 1 else 0.0)),
        wall_time=float(wall_time),
        host_success=standing_base_height is not None and host_rule(q[:, 2], standing_base_height),
    )


def host_rule(base_height: np.ndarray, standing_base_height: float) -> bool:
    """HoST's success rule of the module docstring on a run's base heights (m)."""
    risen = np.flatnonzero(base_height > HOST_RISE * standing_base_height)
    return bool(risen.size) and bool(np.all(base_height[risen[0] :] >= HOST_FLOOR * standing_base_height))
