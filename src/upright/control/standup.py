"""The standing-up strategy (Sec. III, IV-A): balance -> push -> rising -> standing, on top of the WBC.

World frame {I}: origin between the feet, x toward the wall / out of the chair, z up. ``x0`` is the CoM's x at
the start; the push drives the CoM toward the feet, i.e. along ``-sign(x0)``.

- **Balance** until ``push_start``: hold the initial posture.
- **Push** (III-A). On x, the smoothed constant acceleration (11), (25)
  ``a^ref = -sign(x0) K (t - t0) / (t - t0 + K_t)`` is the CoM acceleration command (the feedforward of (6));
  the x part of the CoM impedance is nulled by commanding the observer's position and velocity. That also
  covers the saturation rule of IV-A for the velocity: the commanded velocity is always the estimated one, so
  it never runs ahead of what the robot does.
  On z, the inverted pendulum (12)-(13) of length ``l = |(x0, z0)|`` pivoting at the feet centre. On y, zero.
- **Switch** (III-B): (17) is evaluated every tick on the observer's DCM and VRP with ``v_f^x = 0``.
- **Rising** (III-C): the references go to x = y = 0 and z = z_f of (18). The paper commands zero x and y
  directly; a step of the x reference from where the CoM is at the switch (about 0.1 m ahead, moving back at
  0.3 m/s) makes the spring pull the CoM further back until it has passed the feet, and Talos falls on its back.
  So on every axis the reference follows the DCM plan that (15)-(16) assume: the VRP goes linearly, in T-bar,
  from the value that (15) implies for the DCM at the switch to its final value (0, 0, z_f), and the CoM
  reference integrates ``xdot = (xi - x)/b`` from where the CoM is. The push ends with this plan, which
  starts at the VRP of the push and so continues its force smoothly.
- **Standing**: once the CoM speed stays below ``settle_speed`` and the DCM inside the support polygon shrunk
  by x_off for ``settle_time``, the references hold; the CAM optimizer stops (the standing-up motion is over)
  and the waist and arms return smoothly from its last output to the upright posture (see `_return_to_posture`).
- **Seat** (sitting on a chair): the seat surfaces (`RobotSpec.seat`) are contacts of the WBC like the feet
  through the push, so the seat carries what the feet and hands do not; seat-off is at the switch, where
  their release ramps their normal force to zero over ``seat_release_time``. After the switch only the feet
  may carry the robot, which is what (17) decides. While the thighs sit, each leg is locked between its foot
  and the seat, and the pelvis can only pitch about the hip axis: the CoM moves toward the feet by the
  trunk's pitch (the sit-to-stand of people: the trunk flexes, then the seat is left). The planned upright
  base orientation would contradict that, so until seat-off the base orientation is left free in (3)
  (`WbcReference.free_base`) and the WBC solves for the pitch that the push's CoM command asks for (measured
  on Talos: with the planned orientation, (3) is inconsistent and the QP's torque bounds break for 95 ticks).
  A seat surface being released leaves (3) at once: the thighs are meant to lift. While the base is free
  the CAM optimizer's waist state follows the measured base, so that the optimizer takes the waist over at
  seat-off from where the trunk is (integrating its own, unexecuted pitch made the trunk dive to 38 degrees).
- **Final height**: (18) follows the DCM at the switch; from a chair, whose push barely raises the CoM, it
  gives a crouch (0.78 m on Talos), so z_f is clipped to [standing - ``min_height_drop``, standing +
  ``max_height_gain``].
- **Hands** detach (the WBC's smooth release) at the switch, or earlier when an elbow comes within
  ``elbow_threshold`` of straight: the paper's 40 degrees from the straight arm, which on Talos is the elbow
  angle where the shoulder-to-hand distance is largest (``RobotSpec.elbow_straight``, -0.119 rad, not 0).
  After a release the arm's joint reference moves to the standing pose.

Where the paper gives no value: ``T-bar`` (the switch horizon) is not stated; 0.15 s makes (17) fire, for
TORO's numbers, at a CoM speed near the paper's 0.44 m/s (see tests/test_dcm.py), and is the default here.
``b`` uses the initial CoM height as the average height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
import pinocchio as pin

from upright.control import dcm
from upright.control.arm_swing import IDLE, ArmSwing, ArmSwingConfig, ArmSwingMotion, SwingState
from upright.control.balance import quintic
from upright.control.cam import CamConfig, CamOptimizer, CamReference, CamReferenceConfig, CamSolution
from upright.control.cmp import CmpLimitConfig
from upright.control.contacts import SurfaceContact
from upright.control.observer import CoMObserver, ObserverConfig
from upright.control.wbc import PassivityWbc, WbcReference, WbcResult
from upright.errors import UprightError
from upright.jit import kernel
from upright.model import ModelTerms, RobotModel
from upright.physics import GRAVITY
from upright.records import record


class StandUpError(UprightError):
    """An impossible strategy parameter."""


class Phase(StrEnum):
    BALANCE = "balance"
    PUSH = "push"
    RISING = "rising"
    STANDING = "standing"


PHASE_CODES = {Phase.BALANCE: 0, Phase.PUSH: 1, Phase.RISING: 2, Phase.STANDING: 3}


CMP_LIMIT_FROM = {"off": None, "rising": Phase.RISING, "standing": Phase.STANDING}  # StandUpConfig.cmp_limit
MARGIN_FROM = {"rising": Phase.RISING, "standing": Phase.STANDING}  # StandUpConfig.standing_cop_margin_from

REFERENCE_COM_HEIGHT = 0.876683554301782  # m, Talos's standing CoM height: the size the defaults were tuned at
# The constants of `StandUpConfig` that scale with the robot's size, their values at Talos's size and the power
# of the length scale (standing CoM height over Talos's) they go with: dynamic similarity at the same gravity
# (Froude): lengths as the size, times and speeds as its square root.
SIZE_SCALED = {
    "push_smoothing": (0.05, 0.5),
    "switch_horizon": (0.15, 0.5),
    "settle_speed": (0.05, 0.5),
    "max_height_gain": (0.02, 1.0),
    "min_height_drop": (0.06, 1.0),
    "cmp_max_offset": (CmpLimitConfig.max_offset, 1.0),
    "cmp_momentum_time": (CmpLimitConfig.momentum_time, 0.5),
    "cmp_dcm_margin": (CmpLimitConfig.dcm_margin, 1.0),
}


@dataclass(frozen=True)
class StandUpConfig:
    """Parameters of the strategy (paper values unless said): the scenario's ``[strategy]`` section.

    Attributes:
        push_start: time of the standing-up command (s); the paper's 0.1 s.
        push_acceleration: K of (11) (m/s^2); 5.
        push_smoothing: K_t of (25) (s); the paper's 0.05 at Talos's size.
        switch_horizon: T-bar of (16) (s); not given by the paper, see the module docstring; 0.15 at Talos's
            size.
        elbow_threshold_deg: detach a hand when its elbow is within this angle of straight (degrees); 40.
        elbow_extension: 0: the fixed ``elbow_threshold_deg``, as printed. Else an arm counts as at the
            singularity only once it has also extended by this fraction of its starting angle theta_0 from
            straight: its threshold is ``min(elbow_threshold, (1 - elbow_extension) theta_0)``, beyond the
            paper. With the wall far Talos's arms start 28-45 degrees from straight; the fixed threshold lets go
            at the push's first ticks, before the push has moved the CoM, and the robot falls forward.
        hand_release_time: duration of a hand's release ramp (s).
        seat_release_time: duration of the seat surfaces' release ramp at seat-off (s).
        posture_time: time for the torso, waist and free-arm references to reach the standing pose (s).
        arm_return_time: the same for an arm whose hand let go at the singularity while the DCM lies outside
            the support polygon shrunk by x_off (where (20) acts) (s); None: ``posture_time``. Beyond the paper:
            that arm is straight out in front and the robot must still be kept from falling forward. With both
            hands off the wall Talos's waist cannot hold its upper body with the arms out (the static torque at
            ``torso_2`` is 91-103 N m from the wall at 1.10 m, CoM 0.21 m, against 58.5 at 75 % of its effort;
            6-10 N m with the arms down) and the upper body folds toward the waist's limit; the arms brought
            down sooner, Talos falls less often from there (measured on sweeps, see the README). An arm let go
            with the DCM inside, or at the switch, keeps ``posture_time`` (a quick swing there drove the DCM
            back to the heels: wall at 1.015 m, CoM 0.17 m).
        settle_speed: CoM speed below which the robot counts as still (m/s); 0.05 at Talos's size.
        settle_time: how long it must stay still with the DCM inside the shrunk polygon (s).
        x_off_ratio, x_th_ratio: x_off and x_th of (17) and (20) as fractions of x_cor (paper: 0.02 and 0.05
            of 0.08 m).
        max_height_gain: the final height of (18) is capped at the nominal standing CoM height plus this (m;
            0.02 at Talos's size).
            (18) follows the DCM and knows nothing of the legs: in the wall run it gives 0.94 m, above Talos's
            straight-leg CoM height (0.931 m), and the knees hit their limit (and singularity) at 0 rad.
        min_height_drop: the final height of (18) is at least the nominal standing CoM height minus this (m;
            0.06 at Talos's size).
        standing_height_time: once settled, a final height of (18) below its upper clip (the nominal standing
            CoM height plus ``max_height_gain``) is raised to it along a quintic of this duration (s), beyond the
            paper (`wall`, `chair`: 1 s); 0: (18)'s height held for good, as printed. (18) follows the DCM at
            the switch: where the CoM is moving down then (on Talos's wall grid 17 % of the standing runs) the
            rise ends at the lowest clip, knees bent 1.25 rad, and a settled robot that crouched recovers
            smaller sideways shoves (a knee touches); most starts' (18) lies above the upper clip, so raised
            there every run stands alike (at the nominal height, 2 cm lower, a 25 N s forward shove is still
            creeping at 0.05 m/s 2.4 s on); the chair's rise always ends at the lowest clip. A run then stands
            still from about settled + this time on (README, What does not work yet).
        standing_com_x: where along x the settled robot stands (m, world: ahead of the sole frames' midpoint,
            where the paper's (0, 0, z_f) of III-C puts it; over the soles, `upright.scenarios.build` checks):
            once settled, the CoM reference moves there along a quintic of ``standing_com_time`` (s). Beyond the
            paper; 0, as printed, in every shipped scenario. Talos's soles reach 0.100 m ahead of the ankles and
            0.113 m behind them, so the room a shove's DCM has is a trade: standing 2.5 cm back (the CoM impedance
            damped at 0.8), the balance takes a 30 N s forward shove on the torso with the feet flat and loses
            the 30 N s backward one (README, Push recovery).
        switch_vrp_on_feet: false: (16)-(17) take the observer's VRP, as printed. True: they take it clamped
            along x to the feet's support polygon shrunk by the feet contacts' CoP margin (the CoP range they
            allow), the most the feet alone can hold once the hands (and the seat) let go at the switch.
            Beyond the paper: with the hands' push still in the VRP, (17) fired with a DCM that the feet could
            not bring back (Talos, wall, CoM 0.25 m: switch at DCM 0.071 m, the CoM stopped 0.10 m ahead of
            the feet centre, beyond the usable CoP edge of 0.07 m, and fell forward).
        cmp_limit: from when the WBC limits the desired CoM wrench to what the feet can do
            (`upright.control.cmp`), beyond the paper: ``"rising"`` from the switch, ``"standing"`` once
            settled; ``"off"`` gives the QP the desired wrench as it is, as printed.
        cmp_max_offset: how far beyond the CoP (m) that limit may move the CMP when the moment gives way (0.2
            at Talos's size).
        cmp_dcm_gain: kappa, the DCM convergence that limit protects.
        cmp_momentum: that limit with the angular momentum (`upright.control.cmp`, ``CmpLimitConfig.momentum``):
            the DCM it protects is the one the robot has once the trunk has given its angular momentum back,
            and ``cmp_max_offset`` bounds the moment itself; false: the DCM alone.
        cmp_momentum_time: over how long (s) that angular momentum is taken to be given back (0.3 at Talos's
            size).
        cmp_dcm_margin: how far inside the usable CoP edge (m) the DCM's target lies at most (0.04 at Talos's
            size).
        standing_cop_margin: the feet's CoP margin (m) from the moment the robot has settled, in place of the
            contacts' own (the standing robot's feet stay flat with the CoP nearer their edges than the push
            needs: Talos rocks onto its toes with 1 cm in the push, not when standing), beyond the paper;
            negative: the contacts' own margin throughout.
        standing_cop_margin_from: from when that margin holds, ``"standing"`` once settled or ``"rising"`` from
            the switch (the rise then has the CoP up to it too), beyond the paper.
        use_cam: run the CAM reference and optimizer (off: the planned waist and arm trajectories are commanded
            as they are, a baseline).

    The fields of `SIZE_SCALED` left at None take their Talos value scaled to the robot (`sized`): lengths
    by the length scale s = standing CoM height / Talos's (`REFERENCE_COM_HEIGHT`), times and speeds by its
    square root, as a pendulum's (b = sqrt(z/g)); K, an acceleration, stays. For G1 s = 0.79, for iCub 0.54.
    The ramps' durations (release times, ``posture_time``, ``arm_return_time``, ``settle_time``) are chosen, not
    scaled.
    """

    push_start: float = 0.1
    push_acceleration: float = 5.0
    push_smoothing: float | None = None
    switch_horizon: float | None = None
    elbow_threshold_deg: float = 40.0
    elbow_extension: float = 0.0
    hand_release_time: float = 0.05
    seat_release_time: float = 0.1
    posture_time: float = 1.0
    arm_return_time: float | None = None
    settle_speed: float | None = None
    settle_time: float = 0.2
    x_off_ratio: float = 0.25
    x_th_ratio: float = 0.625
    max_height_gain: float | None = None
    min_height_drop: float | None = None
    standing_height_time: float = 0.0
    standing_com_x: float = 0.0
    standing_com_time: float = 1.0
    switch_vrp_on_feet: bool = False
    cmp_limit: str = "off"
    cmp_max_offset: float | None = None
    cmp_dcm_gain: float = CmpLimitConfig.dcm_gain
    cmp_momentum: bool = CmpLimitConfig.momentum
    cmp_momentum_time: float | None = None
    cmp_dcm_margin: float | None = None
    standing_cop_margin: float = -1.0
    standing_cop_margin_from: str = "standing"
    use_cam: bool = True

    def __post_init__(self) -> None:
        if self.cmp_limit not in CMP_LIMIT_FROM:
            raise StandUpError(f"strategy.cmp_limit must be one of {', '.join(CMP_LIMIT_FROM)}, got {self.cmp_limit!r}")
        if self.standing_cop_margin_from not in MARGIN_FROM:
            raise StandUpError(
                f"strategy.standing_cop_margin_from must be one of {', '.join(MARGIN_FROM)}, "
                f"got {self.standing_cop_margin_from!r}"
            )

    @property
    def elbow_threshold(self) -> float:
        """``elbow_threshold_deg`` in radians."""
        return math.radians(self.elbow_threshold_deg)

    @property
    def cmp_limit_from(self) -> Phase | None:
        """The phase from which the CoM wrench is limited (None: never)."""
        return CMP_LIMIT_FROM[self.cmp_limit]

    def sized(self, name: str, standing_com_height: float) -> float:
        """The value of the `SIZE_SCALED` field ``name`` for a robot whose standing CoM is
        ``standing_com_height`` (m) high: as given, or when None its Talos value scaled to that robot."""
        value = getattr(self, name)
        if value is not None:
            return float(value)
        talos, power = SIZE_SCALED[name]
        return float(talos * (standing_com_height / REFERENCE_COM_HEIGHT) ** power)


@dataclass(frozen=True)
class StandUpTick:
    """What the strategy decided at one tick (world frame, SI)."""

    t: float
    phase: Phase
    com_estimate: np.ndarray
    velocity_estimate: np.ndarray
    acceleration_estimate: np.ndarray
    dcm: np.ndarray
    vrp: np.ndarray
    dcm_cutoff_x: float
    reference: WbcReference
    dcm_reference: np.ndarray
    vrp_reference: np.ndarray
    cam_ref: np.ndarray
    tau_ref: np.ndarray
    cam_regime: str
    cam: CamSolution | None
    arm_swing: SwingState
    wbc: WbcResult


def _shift(
    reference: tuple[np.ndarray, np.ndarray, np.ndarray], axis: int, amount: float, ramp: tuple[float, float, float]
) -> None:
    """Add ``amount`` (m) along ``axis`` to a (position, velocity, acceleration) reference, scaled by a ramp's
    (s, ds/dt, d2s/dt2) (`quintic`), in place."""
    for value, rate in zip(reference, ramp, strict=True):
        value[axis] += rate * amount


@kernel
def _along(
    start: np.ndarray,
    end: np.ndarray,
    joints: np.ndarray,
    s: float,
    ds: float,
    dds: float,
    out: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """Joints ``joints`` on the way from ``start`` (one entry per joint listed) to ``end[joints]`` at the point
    ``(s, s', s'')`` of a profile: positions, rates and accelerations written into ``out`` at those joints."""
    positions, rates, accelerations = out
    for k in range(joints.shape[0]):
        j = joints[k]
        delta = end[j] - start[k]
        positions[j] = start[k] + s * delta
        rates[j], accelerations[j] = ds * delta, dds * delta


class StandUp:
    """Drives a `PassivityWbc` through the phases of the module docstring. ``command(terms, t)`` makes it a
    controller for `upright.run.simulate`; ``ticks`` keeps every tick's `StandUpTick`; ``events`` the times."""

    def __init__(
        self,
        robot: RobotModel,
        wbc: PassivityWbc,
        q0: np.ndarray,
        config: StandUpConfig | None = None,
        dt: float = 0.001,
        *,
        observer: ObserverConfig | None = None,
        cam: CamConfig | None = None,
        arm_swing: ArmSwingConfig | None = None,
    ) -> None:
        """``observer``: the gains of (23)-(24); ``cam``: the motion optimizer (8)-(10) and the gains of the CAM
        reference (21); ``arm_swing``: the standing robot's arm swing (`upright.control.arm_swing`; none by
        default)."""
        self.robot = robot
        self.wbc = wbc
        self.config = c = config or StandUpConfig()
        height = robot.standing_com_height
        self.cam_config = cam or CamConfig()
        self.dt = dt
        self.q0 = np.array(q0, dtype=float)
        self.x0 = robot.com(self.q0)
        self.b = dcm.time_constant(float(self.x0[2]))
        self.horizon = c.sized("switch_horizon", height)
        self.alpha = dcm.alpha(self.horizon, self.b)
        self.pendulum_length = float(np.hypot(self.x0[0], self.x0[2]))
        self.direction = -math.copysign(1.0, float(self.x0[0]))
        self.x_cor = robot.spec.soles[0].x_cor
        self.x_off = self.config.x_off_ratio * self.x_cor
        self.x_th = self.config.x_th_ratio * self.x_cor
        self.observer = CoMObserver(robot.mass, dt, observer or ObserverConfig())
        self.phase = Phase.BALANCE
        self.events: dict[str, float | None] = {
            "push_start": None,
            "hand_detach_left": None,
            "hand_detach_right": None,
            "seat_off": None,
            "switch": None,
            "settled": None,
        }
        self.detach_cause: dict[str, str] = {}
        self.ticks: list[StandUpTick] = []
        self._base_rotation0 = pin.Quaternion(self.q0[3:7]).matrix()
        standing = robot.standing_configuration()
        self._standing = standing[7:]
        upright = pin.Quaternion(standing[3:7]).matrix()  # the base as it stands
        self._joint_indices = np.arange(robot.n_joints)
        self.max_height = height + c.sized("max_height_gain", height)
        self.min_height = height - c.sized("min_height_drop", height)
        self._settle_speed = c.sized("settle_speed", height)
        self._push_smoothing = c.sized("push_smoothing", height)
        self._cmp_limit = CmpLimitConfig(
            c.sized("cmp_max_offset", height),
            c.cmp_dcm_gain,
            momentum=c.cmp_momentum,
            momentum_time=c.sized("cmp_momentum_time", height),
            dcm_margin=c.sized("cmp_dcm_margin", height),
        )
        # Half the width of the two feet's support polygon along y, shrunk by x_off.
        (_, _), (y_lo, y_hi) = robot.support_box(self.x_off)
        self._switch_vrp_x: tuple[float, float] | None = None
        if self.config.switch_vrp_on_feet:  # the CoP range the feet's contacts allow
            feet = [wbc.contacts[sole.name] for sole in robot.spec.soles]
            margin = min(foot.cop_margin for foot in feet if isinstance(foot, SurfaceContact))
            self._switch_vrp_x = robot.support_box(margin)[0]
        self._half_width = max(-y_lo, y_hi)
        self.final_height: float | None = None
        self._switch_time: float | None = None
        self._plans: list[dcm.LinearVrpPlan] = []
        self._plan_com = np.zeros(3)
        self._plan_vel = np.zeros(3)
        self._plan_acc = np.zeros(3)
        self._plan_t = 0.0
        self._still_since: float | None = None
        self._released_at: dict[str, float] = {}
        self._arm_return_time: dict[str, float] = {}  # s, per released hand: `StandUpConfig.arm_return_time`
        self._arm_start: dict[str, np.ndarray] = {}
        self._hands = [h.name for h in robot.spec.hands]
        self._hand_side = dict(zip(self._hands, ("left", "right"), strict=True))  # the spec's (left, right) order
        self._seat = [c.name for c in robot.spec.seat if c.name in wbc.contacts]
        self._elbow = {h.name: robot.joint_index(e) for h, e in zip(robot.spec.hands, robot.spec.elbows, strict=True)}
        self._elbow_threshold = {hand: self._detach_angle(float(self.q0[7 + j])) for hand, j in self._elbow.items()}
        self._arm_joints = {h: wbc.chain(h) for h in self._hands}
        self._last_force = np.array([0.0, 0.0, robot.mass * GRAVITY])
        gains = (self.cam_config.reference_kd, self.cam_config.reference_kp)
        self.cam_reference = CamReference(CamReferenceConfig(self.x_cor, self.x_off, self.x_th, *gains))
        all_arms = np.concatenate([self._arm_joints[h] for h in self._hands])
        self.cam_optimizer = CamOptimizer(
            self._base_rotation0, self.q0[7:], all_arms, robot.position_lower, robot.position_upper, self.cam_config
        )
        self._adopted: set[str] = set()
        self._last_optimized: WbcReference | None = None
        self._arm_masks: dict[bytes, np.ndarray] = {}  # adjusted arm joints -> which of the optimizer's arms
        self._base_log = pin.log3(self._base_rotation0.T @ upright)  # the base's rotation to upright, base frame
        self._base_log_world = self._base_rotation0 @ self._base_log
        swing = arm_swing or ArmSwingConfig()
        self.arm_swing = ArmSwing(ArmSwingMotion.load(swing.motion), robot.joint_names, swing) if swing.motion else None

    # -- per tick ----------------------------------------------------------------------------------------
    def command(self, terms: ModelTerms, t: float) -> WbcResult:
        cfg = self.config
        est = self.observer.update(self._last_force, terms.com, terms.com_velocity)
        xi = dcm.dcm(est.position, est.velocity, self.b)
        v = dcm.vrp(est.position, est.acceleration, self.b)
        v_switch = float(v[0])
        if self._switch_vrp_x is not None:
            v_switch = min(max(v_switch, self._switch_vrp_x[0]), self._switch_vrp_x[1])
        cut_x = float(dcm.cutoff_dcm(v_switch, 0.0, self.alpha))

        if self.phase is Phase.BALANCE and t >= cfg.push_start - 1e-12:
            self.phase = Phase.PUSH
            self.events["push_start"] = t
        if self.phase is Phase.PUSH:
            for hand in self._hands:
                if hand in self.wbc.contacts and hand not in self._released_at:
                    q_elbow = terms.q[7 + self._elbow[hand]]
                    if abs(q_elbow - self.robot.spec.elbow_straight) < self._elbow_threshold[hand]:
                        quick = cfg.arm_return_time
                        outside = abs(float(xi[0])) > self.x_cor - self.x_off  # where (20) acts
                        back = quick if outside and quick is not None else cfg.posture_time
                        self._release(hand, t, terms, "singularity", back)
            if dcm.switch_condition(float(xi[0]), v_switch, 0.0, self.alpha):  # (17)
                self._start_rising(t, xi, v, terms)
        if self.phase is Phase.RISING:
            self._check_settled(t, est.velocity, xi)

        reference, dcm_ref, vrp_ref = self._reference(t, est, terms)
        rising = self.phase in (Phase.RISING, Phase.STANDING)
        l_ref, tau_ref = self.cam_reference.update(rising, float(xi[0]), float(self._last_force[2]), self.dt)
        solution = None
        if cfg.use_cam and self.phase is not Phase.STANDING:
            reference, solution = self._optimize_cam(t, terms, reference, l_ref, rising)
            self._last_optimized = reference
        elif cfg.use_cam and self._last_optimized is not None:
            reference = self._return_to_posture(t, reference)
        swing = IDLE
        if self.arm_swing is not None:
            swing = self.arm_swing.update(t, float(terms.centroidal_momentum[4]), self.phase is Phase.STANDING)
            reference = self.arm_swing.apply(reference, swing)
        result = self.wbc.command(terms, reference, t)
        self._last_force = result.qp.com_wrench[:3]
        self.ticks.append(
            record(
                StandUpTick,
                t=t,
                phase=self.phase,
                com_estimate=est.position,
                velocity_estimate=est.velocity,
                acceleration_estimate=est.acceleration,
                dcm=xi,
                vrp=v,
                dcm_cutoff_x=cut_x,
                reference=reference,
                dcm_reference=dcm_ref,
                vrp_reference=vrp_ref,
                cam_ref=l_ref,
                tau_ref=tau_ref,
                cam_regime=self.cam_reference.regime,
                cam=solution,
                arm_swing=swing,
                wbc=result,
            )
        )
        return result

    def _detach_angle(self, elbow0: float) -> float:
        """The elbow's angle from straight (rad) below which its hand detaches, for an arm starting at
        ``elbow0`` (rad): `StandUpConfig.elbow_threshold`, or less by ``elbow_extension``."""
        cfg = self.config
        start = abs(elbow0 - self.robot.spec.elbow_straight)
        if cfg.elbow_extension == 0.0:
            return cfg.elbow_threshold
        return min(cfg.elbow_threshold, (1.0 - cfg.elbow_extension) * start)

    def release_time(self, contact: str) -> float | None:
        """When the strategy released a hand or seat surface (s), None if it has not."""
        if contact in self._seat:
            return self.events["seat_off"]
        return self._released_at.get(contact)

    def _return_to_posture(self, t: float, planned: WbcReference) -> WbcReference:
        """Standing: the standing-up motion is over, and the waist and arms go from where the optimizer left
        them to the planned upright posture in ``posture_time`` (the optimizer keeps the CAM at zero, which
        would leave the waist pitched by the push for good)."""
        last = self._last_optimized
        assert last is not None and self.events["settled"] is not None
        s, ds, _ = quintic(t, self.events["settled"], self.config.posture_time)
        err = pin.log3(last.base_rotation.T @ planned.base_rotation)
        rotation = last.base_rotation @ pin.exp3(s * err)
        joints = last.joint_positions + s * (planned.joint_positions - last.joint_positions)
        joint_vel = ds * (planned.joint_positions - last.joint_positions)
        return replace(
            planned,
            base_rotation=rotation,
            base_angular_velocity=ds * (last.base_rotation @ err),
            base_angular_acceleration=np.zeros(3),
            joint_positions=joints,
            joint_velocities=joint_vel,
            joint_accelerations=np.zeros_like(joints),
        )

    def _optimize_cam(
        self, t: float, terms: ModelTerms, planned: WbcReference, l_ref: np.ndarray, rising: bool
    ) -> tuple[WbcReference, CamSolution]:
        """II-C: the waist (from the start) and the arms whose hands have let go (after, unless
        `CamConfig.arms` is false) induce l_c^ref; the optimized trajectory replaces the planned
        one in the command. The optimizer gives positions and rates; their acceleration feedforward is the
        plan's (from the switch on or throughout) or zero (`CamConfig.planned_acceleration`), and the WBC
        follows the rest by its impedance.
        ``rising``: from the switch on, as for the CAM reference (`CamConfig.weight_of`)."""
        active = self.wbc.active_contact_names(t)
        free = self.wbc.free_joints(active)
        if planned.free_base:
            # The WBC ignores the base orientation command while the thighs sit: (3) gives the trunk the pitch
            # that the CoM command asks for. The optimizer's waist state follows the measured base, so that it
            # does not integrate a pitch nobody executes and then command it at seat-off.
            self.cam_optimizer.adopt_waist(terms.base_rotation)
        adjusted = []
        for hand in self._hands:
            if hand not in active and self.cam_config.arms:
                if hand not in self._adopted:  # the double-support problem starts where the arm is
                    self.cam_optimizer.adopt_arms(terms.q[7:], self._arm_joints[hand])
                    self._adopted.add(hand)
                adjusted.extend(self._arm_joints[hand].tolist())
        adjusted_arr = np.array(adjusted, dtype=int)
        sol = self.cam_optimizer.solve(
            terms,
            list(active),
            free,
            adjusted_arr,
            l_ref,
            planned.com_velocity,
            planned.base_rotation,
            planned.base_angular_velocity,
            planned.joint_positions,
            planned.joint_velocities,
            self.dt,
            rising=rising,
            acting=self.cam_reference.regime == "outside",
        )
        joints, joint_vel, joint_acc = (
            planned.joint_positions.copy(),
            planned.joint_velocities.copy(),
            planned.joint_accelerations.copy(),
        )
        arms = self.cam_optimizer.arm_joints
        mask = self._arm_masks.get(adjusted_arr.tobytes())
        if mask is None:
            mask = self._arm_masks[adjusted_arr.tobytes()] = np.isin(arms, adjusted_arr)
        joints[arms[mask]] = sol.arm_positions[mask]
        joint_vel[arms[mask]] = sol.arm_velocities[mask]
        planned_acceleration = self.cam_config.planned_acceleration_in(rising)
        if not planned_acceleration:
            joint_acc[arms[mask]] = 0.0
        reference = record(
            WbcReference,
            com=planned.com,
            com_velocity=planned.com_velocity,
            com_acceleration=planned.com_acceleration,
            base_rotation=sol.base_rotation,
            base_angular_velocity=sol.base_angular_velocity,
            base_angular_acceleration=planned.base_angular_acceleration if planned_acceleration else np.zeros(3),
            joint_positions=joints,
            joint_velocities=joint_vel,
            joint_accelerations=joint_acc,
            free_base=planned.free_base,
        )
        return reference, sol

    def _release(self, hand: str, t: float, terms: ModelTerms, cause: str, return_time: float) -> None:
        """Let ``hand`` go; its arm's reference then returns to the standing pose in ``return_time`` (s)."""
        self.wbc.release(hand, t, self.config.hand_release_time)
        self._released_at[hand] = t
        self._arm_return_time[hand] = return_time
        self._arm_start[hand] = terms.q[7:][self._arm_joints[hand]].copy()
        self.events[f"hand_detach_{self._hand_side[hand]}"] = t
        self.detach_cause[hand] = cause

    def _start_rising(self, t: float, xi: np.ndarray, v: np.ndarray, terms: ModelTerms) -> None:
        self.phase = Phase.RISING
        self._start_balance(Phase.RISING)
        self.events["switch"] = t
        self._switch_time = t
        z_f = dcm.final_height(float(xi[2]), float(v[2]), self.alpha)  # (18)
        z_f = min(max(z_f, self.min_height), self.max_height)
        self.final_height = z_f
        final = (0.0, 0.0, z_f)  # v_f^x = v_f^y = 0 (III-C)
        self._plans = []
        for axis in range(3):
            v0 = (float(xi[axis]) - (1.0 - self.alpha) * final[axis]) / self.alpha  # (15) solved for v_0
            self._plans.append(
                dcm.LinearVrpPlan(xi0=float(xi[axis]), v0=v0, v_final=final[axis], horizon=self.horizon, b=self.b)
            )
        self._plan_com = np.array(terms.com, dtype=float)
        self._plan_t = t
        for hand in self._hands:
            if hand in self.wbc.contacts and hand not in self._released_at:
                self._release(hand, t, terms, "switch", self.config.posture_time)
        for seat in self._seat:
            self.wbc.release(seat, t, self.config.seat_release_time, lift=True)  # the thighs are to lift
        if self._seat:
            self.events["seat_off"] = t

    def _check_settled(self, t: float, velocity: np.ndarray, xi: np.ndarray) -> None:
        inside = abs(xi[0]) <= self.x_cor - self.x_off and abs(xi[1]) <= self._half_width
        if np.linalg.norm(velocity) < self._settle_speed and inside:
            if self._still_since is None:
                self._still_since = t
            elif t - self._still_since >= self.config.settle_time - 1e-12:
                self.phase = Phase.STANDING
                self.events["settled"] = t
                self._start_balance(Phase.STANDING)
        else:
            self._still_since = None

    def _start_balance(self, phase: Phase) -> None:
        """Entering ``phase`` (rising or standing): the parts of the standing balance of `StandUpConfig` that
        start there (the feet's standing CoP margin; the CoM wrench limited to what they can do)."""
        c = self.config
        if c.standing_cop_margin >= 0.0 and MARGIN_FROM[c.standing_cop_margin_from] is phase:
            for sole in self.robot.spec.soles:
                contact = self.wbc.contacts[sole.name]
                assert isinstance(contact, SurfaceContact)
                contact.set_cop_margin(c.standing_cop_margin)
        if c.cmp_limit_from is phase:
            self.wbc.set_cmp_limit(self._cmp_limit)

    def _push_acceleration(self, t: float) -> float:
        """(11) smoothed by (25)."""
        c = self.config
        s = max(t - c.push_start, 0.0)
        return self.direction * c.push_acceleration * s / (s + self._push_smoothing)

    # -- references --------------------------------------------------------------------------------------
    def _reference(self, t: float, est, terms: ModelTerms) -> tuple[WbcReference, np.ndarray, np.ndarray]:
        cfg = self.config
        com = self.x0.copy()
        vel = np.zeros(3)
        acc = np.zeros(3)
        if self.phase is Phase.PUSH:
            a_x = self._push_acceleration(t)
            com[0], vel[0], acc[0] = est.position[0], est.velocity[0], a_x  # x impedance nulled
            com[1] = vel[1] = acc[1] = 0.0
            com[2], vel[2], acc[2] = self._pendulum(float(est.position[0]), float(est.velocity[0]), a_x)  # (12)
        elif self.phase in (Phase.RISING, Phase.STANDING):
            assert self._switch_time is not None
            if t > self._plan_t:
                for axis, plan in enumerate(self._plans):
                    x_next, xd, xdd = plan.com_step(
                        float(self._plan_com[axis]), self._plan_t - self._switch_time, t - self._plan_t
                    )
                    self._plan_com[axis], self._plan_vel[axis], self._plan_acc[axis] = x_next, xd, xdd
                self._plan_t = t
            com, vel, acc = self._plan_com.copy(), self._plan_vel.copy(), self._plan_acc.copy()
            settled, z_f = self.events["settled"], self.final_height
            if cfg.standing_height_time and settled is not None and z_f is not None and z_f < self.max_height:
                lift = self.max_height - z_f  # standing_height_time: up to (18)'s upper clip once settled
                _shift((com, vel, acc), 2, lift, quintic(t, settled, cfg.standing_height_time))
            if cfg.standing_com_x and settled is not None:  # where the settled robot stands, beyond the paper
                _shift((com, vel, acc), 0, cfg.standing_com_x, quintic(t, settled, cfg.standing_com_time))
        s, ds, dds = quintic(t, cfg.push_start, cfg.posture_time)
        rot = self._base_rotation0.dot(pin.exp3(s * self._base_log))
        omega = ds * self._base_log_world
        alpha_b = dds * self._base_log_world
        n = len(self._standing)
        posture = joints, joint_vel, joint_acc = np.empty(n), np.empty(n), np.empty(n)
        _along(self.q0[7:], self._standing, self._joint_indices, s, ds, dds, posture)
        for hand, t_r in self._released_at.items():  # a released arm from where it let go
            sa, dsa, ddsa = quintic(t, t_r, self._arm_return_time[hand])
            _along(self._arm_start[hand], self._standing, self._arm_joints[hand], sa, dsa, ddsa, posture)
        seated = any(seat in self.wbc.contacts for seat in self._seat)
        free_base = seated and self.phase is not Phase.BALANCE
        reference = record(
            WbcReference,
            com=com,
            com_velocity=vel,
            com_acceleration=acc,
            base_rotation=rot,
            base_angular_velocity=omega,
            base_angular_acceleration=alpha_b,
            joint_positions=joints,
            joint_velocities=joint_vel,
            joint_accelerations=joint_acc,
            free_base=free_base,
        )
        return reference, dcm.dcm(com, vel, self.b), dcm.vrp(com, acc, self.b)

    def _pendulum(self, x: float, xd: float, xdd: float) -> tuple[float, float, float]:
        """(12)-(13): the CoM on a pendulum of length l about the feet centre."""
        length = self.pendulum_length
        theta = math.asin(max(-1.0, min(1.0, x / length)))
        cos, sin = math.cos(theta), math.sin(theta)
        theta_d = xd / (length * cos)
        theta_dd = (xdd / length + sin * theta_d**2) / cos
        return length * cos, -length * sin * theta_d, -length * (sin * theta_dd + cos * theta_d**2)
