"""An arm swing that takes a shove's angular momentum off the trunk while standing (beyond the paper).

A shove on the upper body gives the robot centroidal angular momentum (30 N s on Talos's torso, 0.41 m above
its CoM: 12 N m s), which the feet can only give back through a CoP at their edge. The standing balance
(`upright.control.cmp`) then lets the trunk pitch with it (the hip strategy): on Talos, 55 degrees after a
30 N s backward shove, the soles rocking 4 degrees. Arms that swing the same way as the trunk would pitch take
that momentum instead: the whole-body optimal recovery of `upright recover` finds exactly that (Talos: the
shoulders yaw and the arms rise forward, taking 9 of 9.7 N m s while the trunk stays within 17 degrees).

The swing is a recorded motion, an `ArmSwingMotion`: the arm joints' offsets from their reference over time,
taken from such a plan (`from_plan`; Talos's ships as ``robots/motions/talos-arm-swing-backward.toml``, from
``upright recover talos --impulse -30``; ``talos-arm-swing-forward`` answers a forward shove, from the plan of
``upright recover talos --impulse 30`` standing 1 cm further back, as played with ``strategy.standing_com_x``
-0.01). A velocity-level optimizer such as (8)-(10) cannot find it from
standing: there Talos's shoulders only yaw and roll, and a roll turns into a pitch only after a yaw that
itself moves no momentum. `ArmSwing` plays it once the robot stands (``Phase.STANDING``) still and the measured
CAM about y passes ``trigger`` in the motion's direction (``ArmSwingMotion.cam_sign``): at ``scale`` times the
recorded offsets once the CAM reaches ``nominal``, in proportion below it (the largest CAM within
``grading_time`` of the trigger). The offsets and their rates are added to the arm joints' reference, not
their acceleration: the WBC's feedforward (6) would then ask the feet for the momentum rate the arms take, and
the trunk would keep the shove's momentum; without it the arms' reaction turns the trunk back upright. After
the motion the offsets return to zero in ``return_time`` s, and the swing can fire again once they have.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from upright.control.balance import quintic
from upright.control.wbc import WbcReference
from upright.errors import UprightError


class ArmSwingError(UprightError):
    """An arm swing that cannot be read or does not fit the robot."""


@dataclass(frozen=True)
class ArmSwingConfig:
    """The scenario's ``[arm_swing]`` section (SI units).

    Attributes:
        motion: a motion shipped in ``upright/robots/motions`` (its name without ``.toml``) or the path of a TOML
            file of the same form; ``""`` (the default): no swing.
        trigger: the measured CAM about y (N m s, in the motion's direction) that starts the swing.
        nominal: the CAM (N m s) at which the swing plays at ``scale``; below it in proportion.
        scale: the recorded offsets' multiple at ``nominal``.
        grading_time: how long after the trigger (s) a growing CAM still grows the swing.
        quiet_time: the swing is armed once the CAM has stayed within half the trigger this long (s) while
            standing, and stays armed until it fires or the CAM passes the trigger the other way: it answers a
            shove from rest, not the momentum the balance itself moves while recovering from another.
        return_time: after the motion's last row, its offsets return to zero along a quintic in this many s.
    """

    motion: str = ""
    trigger: float = 2.0
    nominal: float = 10.0
    scale: float = 0.8
    grading_time: float = 0.3
    quiet_time: float = 0.3
    return_time: float = 1.0

    def __post_init__(self) -> None:
        if not (self.trigger > 0.0 and self.nominal > 0.0 and self.scale >= 0.0):
            raise ArmSwingError("arm_swing.trigger and arm_swing.nominal must be > 0, arm_swing.scale >= 0")
        if min(self.grading_time, self.return_time, self.quiet_time) < 0.0:
            raise ArmSwingError("arm_swing.grading_time, return_time and quiet_time must be >= 0")


@dataclass(frozen=True)
class ArmSwingMotion:
    """Arm joint offsets (rad) from their reference, ``offsets[k]`` at ``k * dt`` s, for the joints ``joints``;
    the motion answers a CAM about y of sign ``cam_sign``; ``source`` says where it comes from."""

    joints: tuple[str, ...]
    dt: float
    offsets: np.ndarray
    cam_sign: float
    source: str = ""

    def __post_init__(self) -> None:
        shape = np.shape(self.offsets)
        if len(shape) != 2 or shape[0] < 2 or shape[1] != len(self.joints) or not self.dt > 0.0:
            raise ArmSwingError(
                f"an arm swing needs dt > 0 and at least 2 rows of {len(self.joints)} offsets, got {shape}"
            )
        if self.cam_sign not in (-1.0, 1.0) or not np.all(np.isfinite(self.offsets)):
            raise ArmSwingError("an arm swing's cam_sign must be -1 or 1 and its offsets finite")

    @property
    def duration(self) -> float:
        return (len(self.offsets) - 1) * self.dt

    def at(self, time: float, return_time: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The offsets (rad) and their rates (rad/s) ``time`` s into the motion: linear between rows; after the
        last row, its offsets brought back to zero along a quintic over ``return_time`` s; zero outside."""
        last = self.offsets[-1]
        if self.duration <= time < self.duration + return_time:
            s, ds, _ = quintic(time, self.duration, return_time)
            return (1.0 - s) * last, -ds * last
        if not 0.0 <= time < self.duration:
            zero = np.zeros(len(last))
            return zero, zero.copy()
        k = min(int(time / self.dt), len(self.offsets) - 2)
        f = time / self.dt - k
        step = self.offsets[k + 1] - self.offsets[k]
        return self.offsets[k] + f * step, step / self.dt

    @staticmethod
    def load(name: str) -> ArmSwingMotion:
        """A shipped motion by name, or a TOML file by path (`ArmSwingMotion.to_toml`'s form)."""
        path = Path(name)
        if path.suffix != ".toml":
            shipped = resources.files("upright.robots") / "motions" / f"{name}.toml"
            if not shipped.is_file():
                known = sorted(p.name[:-5] for p in (resources.files("upright.robots") / "motions").iterdir())
                raise ArmSwingError(f"no arm swing {name!r}: shipped are {', '.join(known)}, or give a .toml path")
            text = shipped.read_text()
        else:
            try:
                text = path.read_text()
            except OSError as exc:
                raise ArmSwingError(f"cannot read the arm swing {path}: {exc.strerror}") from None
        try:
            data = tomllib.loads(text)
            return ArmSwingMotion(
                tuple(data["joints"]),
                float(data["dt"]),
                np.array(data["offsets"], dtype=float),
                float(data["cam_sign"]),
                str(data.get("source", "")),
            )
        except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ArmSwingError(f"the arm swing {name} is not a motion file: {exc}") from None

    def to_toml(self) -> str:
        """The motion as TOML, readable by `load`."""
        rows = ",\n".join("  [" + ", ".join(f"{x:.4f}" for x in row) + "]" for row in self.offsets)
        return (  # a JSON string is a TOML basic string
            f"source = {json.dumps(self.source)}\n"
            f"cam_sign = {self.cam_sign:.0f}   # the CAM about y of the shove it answers\n"
            f"dt = {self.dt}   # s between rows\n"
            f"joints = {json.dumps(list(self.joints))}\n"
            f"offsets = [   # rad, from the joints' reference\n{rows},\n]\n"
        )

    @staticmethod
    def from_plan(
        joint_names: Sequence[str], joints: Sequence[str], standing: np.ndarray, joint_positions: np.ndarray,
        plan_dt: float, *, cam: float, every: float = 0.02, source: str = "",
    ) -> ArmSwingMotion:  # fmt: skip
        """The offsets of ``joints`` (e.g. the spec's ``arms`` group) from ``standing`` along a plan's joint
        positions (columns in ``joint_names``' order, rows ``plan_dt`` s apart), every ``every`` s; ``cam``: the
        CAM about y (N m s) the plan starts from, whose sign the motion answers."""
        step = max(1, round(every / plan_dt))
        index = joint_indices(joint_names, joints)
        rows = np.asarray(joint_positions, float)[::step][:, index] - np.asarray(standing, float)[index]
        return ArmSwingMotion(tuple(joints), step * plan_dt, rows, math.copysign(1.0, cam), source)


def joint_indices(joint_names: Sequence[str], joints: Sequence[str]) -> np.ndarray:
    """The places of ``joints`` among a robot's ``joint_names``; an `ArmSwingError` naming any it lacks."""
    missing = [j for j in joints if j not in joint_names]
    if missing:
        raise ArmSwingError(f"the arm swing moves joints this robot does not have: {', '.join(missing)}")
    names = list(joint_names)
    return np.array([names.index(j) for j in joints], dtype=int)


@dataclass(frozen=True)
class SwingState:
    """What the swing does at one tick: its amplitude (0 idle) and seconds into the motion (NaN idle)."""

    amplitude: float
    time: float


IDLE = SwingState(0.0, math.nan)


class ArmSwing:
    """Plays an `ArmSwingMotion` on the arm joints of a robot's reference, as the module docstring says."""

    def __init__(self, motion: ArmSwingMotion, joint_names: Sequence[str], config: ArmSwingConfig) -> None:
        self.index = joint_indices(joint_names, motion.joints)
        self.motion = motion
        self.config = config
        self._start: float | None = None
        self._peak = 0.0
        self._armed = False
        self._quiet_since: float | None = None

    def update(self, t: float, cam_y: float, standing: bool) -> SwingState:
        """Advance to ``t`` (s) with the measured CAM about y (N m s); ``standing``: the robot has stood up."""
        c = self.config
        along = self.motion.cam_sign * cam_y
        if self._start is not None and t - self._start >= self.motion.duration + c.return_time:
            self._start = None  # played
        if self._start is None:
            if not standing or abs(cam_y) >= 0.5 * c.trigger:
                quiet, self._quiet_since = False, None
            else:
                self._quiet_since = t if self._quiet_since is None else self._quiet_since
                quiet = t - self._quiet_since >= c.quiet_time
            if not (self._armed and along > c.trigger):
                self._armed = quiet or (self._armed and abs(cam_y) < c.trigger)
                return IDLE
            self._start, self._peak, self._armed, self._quiet_since = t, along, False, None
        if t - self._start <= c.grading_time:
            self._peak = max(self._peak, along)
        return SwingState(c.scale * min(1.0, self._peak / c.nominal), t - self._start)

    def apply(self, reference: WbcReference, state: SwingState) -> WbcReference:
        """``reference`` with the swing's offsets and rates added to its arm joints (their acceleration left)."""
        if state.amplitude == 0.0:
            return reference
        offset, rate = self.motion.at(state.time, self.config.return_time)
        joints = np.array(reference.joint_positions, dtype=float)
        velocities = np.array(reference.joint_velocities, dtype=float)
        joints[self.index] += state.amplitude * offset
        velocities[self.index] += state.amplitude * rate
        return replace(reference, joint_positions=joints, joint_velocities=velocities)
