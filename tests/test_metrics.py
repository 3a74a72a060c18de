"""The verdict of a run from synthetic records: success, the fall criteria and the failure categories."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from upright.metrics import CATEGORIES, Events, Metrics, SupportPolygon, evaluate

DT = 0.01
SUPPORT = SupportPolygon((-0.09, 0.075), (-0.13, 0.13))
STANDING = 0.88
FEET = {"left_sole_link", "right_sole_link"}
HANDS = {"arm_left_7_link": 0.4, "arm_right_7_link": 0.4}  # released at 0.4 s


def _q(pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    q = np.zeros((len(pitch), 7))
    for k, (p, r) in enumerate(zip(pitch, roll, strict=True)):
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(r, p, 0.0))
        q[k, 3:] = [quat.x, quat.y, quat.z, quat.w]
    return q


def _evaluate(
    com: np.ndarray,
    *,
    pitch: np.ndarray | None = None,
    roll: np.ndarray | None = None,
    bodies: list[str] | None = None,
    switch: float | None = 0.5,
    push: tuple[float, float] | None = None,
    foot_tilt: np.ndarray | None = None,
) -> Metrics:
    n = len(com)
    t = np.arange(n) * DT
    zero = np.zeros(n)
    com_velocity = np.gradient(com, DT, axis=0)
    return evaluate(
        t=t,
        q=_q(zero if pitch is None else pitch, zero if roll is None else roll),
        com=com,
        com_velocity=com_velocity,
        dcm_xy=com[:, :2] + 0.3 * com_velocity[:, :2],
        contact_bodies=tuple(bodies or [",".join(sorted(FEET))] * n),
        feet=FEET,
        supports=dict(HANDS),
        support=SUPPORT,
        standing_com_height=STANDING,
        events=Events(0.1, 0.4, 0.4, None, {}, switch, None),
        com_wrench_x=zero,
        mass=90.0,
        torque_ratio=np.zeros((n, 2)),
        foot_tilt_deg=zero if foot_tilt is None else foot_tilt,
        qp_failures=0,
        wall_time=1.0,
        push=push,
    )


def _still(n: int = 400, x: float = 0.0) -> np.ndarray:
    com = np.zeros((n, 3))
    com[:, 0], com[:, 2] = x, STANDING
    return com


def _falling(direction: tuple[float, float], n: int = 400, start: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """A CoM that leaves over ``direction`` and a tilt that grows with it (deg), from tick ``start``."""
    com = _still(n)
    s = np.clip((np.arange(n) - start) * DT, 0.0, None)
    com[:, 0] += direction[0] * 0.5 * s
    com[:, 1] += direction[1] * 0.5 * s
    com[:, 2] -= 0.3 * s
    return com, np.radians(40.0 * s)


def test_standing_still_is_a_success_from_the_first_tick() -> None:
    m = _evaluate(_still())
    assert m.success and not m.fall and m.category is None and m.failure_reason is None
    assert m.events.settled == 0.0


@pytest.mark.parametrize(
    ("direction", "category"),
    [((1.0, 0.0), "fell_forward"), ((-1.0, 0.0), "fell_backward"), ((0.2, -1.0), "fell_sideways")],
)
def test_a_fall_is_named_by_its_direction(direction: tuple[float, float], category: str) -> None:
    com, tilt = _falling(direction)
    pitch = tilt * np.sign(direction[0]) if abs(direction[0]) >= abs(direction[1]) else np.zeros_like(tilt)
    roll = tilt if abs(direction[1]) > abs(direction[0]) else np.zeros_like(tilt)
    m = _evaluate(com, pitch=pitch, roll=roll)
    assert m.fall and not m.success and m.category == category
    first = 200 + math.ceil(45.0 / 40.0 / DT + 1e-9)  # the first tick whose tilt is past 45 degrees
    assert f"at t = {first * DT:.2f} s" in (m.failure_reason or "")


def test_a_body_touching_after_its_grace_is_named() -> None:
    n = 400
    bodies = [",".join(sorted(FEET | set(HANDS)))] * 60 + [",".join(sorted(FEET))] * n
    bodies = bodies[:n]
    bodies[300] = ",".join(sorted(FEET | {"leg_left_4_link"}))  # a knee, any time
    m = _evaluate(_still(n), bodies=bodies)
    assert m.category == "body_touched" and m.touched == ["leg_left_4_link"]
    assert "leg_left_4_link" in (m.failure_reason or "")


def test_a_hand_may_touch_until_its_release_plus_the_grace() -> None:
    n = 400
    hands = ",".join(sorted(FEET | set(HANDS)))
    ok = [hands] * 69 + [",".join(sorted(FEET))] * (n - 69)  # hands off at 0.68 s < 0.4 + 0.3
    assert not _evaluate(_still(n), bodies=ok).fall
    late = [hands] * 71 + [",".join(sorted(FEET))] * (n - 71)  # still on the wall at 0.70 s
    m = _evaluate(_still(n), bodies=late)
    assert m.category == "body_touched" and set(m.touched) == set(HANDS)


def test_never_switched_and_not_settled_are_told_apart() -> None:
    ahead = _still(x=0.2)  # still, but with the CoM outside the shrunk support polygon: never settles
    assert _evaluate(ahead, switch=None).category == "never_switched"
    m = _evaluate(ahead, switch=0.5)
    assert m.category == "not_settled" and not m.fall
    assert "did not settle" in (m.failure_reason or "")


def test_nan_in_the_state_is_a_divergence() -> None:
    com = _still()
    com[250] = np.nan
    m = _evaluate(com)
    assert m.category == "diverged" and m.fall


def test_every_category_is_in_the_documented_list() -> None:
    assert len(set(CATEGORIES)) == len(CATEGORIES) == 8
    assert math.isclose(SUPPORT.centre[0], -0.0075)


def _shoved(n: int, out: tuple[int, int], x: float = 0.12) -> np.ndarray:
    """Standing still but for ticks ``out`` (start, end), when the CoM sits ``x`` (m) ahead, past the polygon."""
    com = _still(n)
    com[out[0] : out[1], 0] = x
    return com


def test_a_push_after_standing_gives_two_seconds_after_its_end_to_stand_still_again() -> None:
    com = _shoved(600, (352, 420))  # out of the polygon from 3.52 to 4.2 s, still again from 4.2 s
    without = _evaluate(com)
    assert not without.success and "after the 3.10 s deadline" in without.failure_reason
    pushed = _evaluate(com, push=(3.5, 3.6))
    assert pushed.success and pushed.events.settled == pytest.approx(4.2, abs=0.02)
    late = _evaluate(_shoved(600, (352, 570)), push=(3.5, 3.6))  # still again only at 5.7 s > 3.6 + 2
    assert not late.success and "after the 5.60 s deadline" in late.failure_reason


def test_a_bow_past_45_degrees_is_a_fall_even_when_the_robot_stands_still_again_and_its_peak_is_told() -> None:
    """The base pitching back to 55 degrees and up again, the CoM over the feet throughout (the 30 N s backward
    shove on the torso after the wall run): it counts as a fall, and the metrics say how far and when."""
    n = 600
    s = np.arange(n) * DT
    pitch = np.radians(-55.0 * np.sin(np.pi * (s - 3.5) / 1.6) * ((s >= 3.5) & (s <= 5.1)))
    m = _evaluate(_still(n), pitch=pitch, push=(3.5, 3.6))
    assert m.fall and not m.success and "tilted more than 45 degrees" in (m.failure_reason or "")
    assert m.max_base_tilt_deg == pytest.approx(55.0, abs=0.05)
    assert m.max_base_tilt_time == pytest.approx(4.3, abs=DT)
    assert m.events.settled is not None and m.events.settled < 5.2  # standing still again: what the CLI shows
    assert _evaluate(_still(n)).max_base_tilt_deg == pytest.approx(0.0, abs=1e-9)


def test_the_soles_tilt_from_the_push_on_is_told_apart_from_the_rise_s() -> None:
    """A foot rocking 6 degrees in the rise and 0.5 after a shove at 3.5 s: the push table judges the 0.5."""
    n = 600
    tilt = np.where(np.arange(n) * DT < 1.0, 6.0, 0.5)
    tilt[400] = 0.8  # the largest after the push
    pushed = _evaluate(_still(n), push=(3.5, 3.6), foot_tilt=tilt)
    assert pushed.max_foot_tilt_deg == 6.0 and pushed.max_foot_tilt_after_push_deg == 0.8
    assert _evaluate(_still(n), foot_tilt=tilt).max_foot_tilt_after_push_deg is None  # no push, no figure


def test_a_push_after_3_1_s_must_find_the_robot_standing() -> None:
    com = _shoved(600, (0, 320))  # never standing before 3.2 s, then a push at 3.5 s
    m = _evaluate(com, push=(3.5, 3.6))
    assert not m.success and m.failure_reason == "it was not standing still by 3.1 s, before the push at 3.50 s"
    early = _evaluate(_shoved(600, (100, 250)), push=(1.0, 1.1))  # a push during the rise: 3.1 s as without
    assert early.success


def test_host_rule_needs_the_rise_and_no_fall_back_below_the_floor() -> None:
    """HoST's G1 thresholds: above 0.7 m once, never below 0.5 m after (the standing base at 0.7847 m)."""
    from upright.metrics import G1_STANDING_BASE_HEIGHT, host_rule

    h = G1_STANDING_BASE_HEIGHT
    rise = np.concatenate([np.linspace(0.3, 0.75, 50), np.full(50, 0.75)])
    assert host_rule(rise, h)
    assert not host_rule(np.full(100, 0.69), h)  # never above 0.7 m
    sank = rise.copy()
    sank[80:] = 0.49  # back below 0.5 m after rising
    assert not host_rule(sank, h)
    dipped_before = rise.copy()
    dipped_before[:10] = 0.2  # below 0.5 m before it rose: allowed
    assert host_rule(dipped_before, h)
    assert host_rule(2.0 * rise, 2.0 * h)  # thresholds scale with the standing base height
