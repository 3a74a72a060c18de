"""The physics: MuJoCo stepping the generated model under joint torques, and what sensors read from it.

States are exchanged in Pinocchio's convention, so that the controller never sees MuJoCo's:

- ``q = (p_b, quat_b (x, y, z, w), joints)``, MuJoCo stores the quaternion as (w, x, y, z);
- ``v = (v_b, w_b, qdot)`` with ``v_b`` the base linear velocity in the **base** frame; MuJoCo's free joint
  stores it in the world frame (its angular part is in the base frame in both).

The only inputs are the joint torques (through the motors) and, when a run asks for them, external pushes
(`Push`, applied at the CoM of one body for a given time). Nothing else acts on the robot.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from upright.errors import SimulationError
from upright.model import RobotModel
from upright.sim.mjcf import PhysicsConfig, build_mjcf
from upright.sim.scene import Scene


@dataclass(frozen=True)
class SensorConfig:
    """Sensor imperfections.

    Attributes:
        joint_position_noise: standard deviation of white noise on joint angles (rad).
        joint_velocity_noise: standard deviation on joint rates (rad/s).
        base_noise: standard deviation on base position (m) and on the base orientation (rad, a small rotation).
        base_velocity_noise: standard deviation on base linear (m/s) and angular (rad/s) velocity.
        delay_ticks: the measurement handed out at tick k is the state of tick k - delay_ticks.

    The noise's seed is the run's (`Simulator`'s ``seed``).
    """

    joint_position_noise: float = 0.0
    joint_velocity_noise: float = 0.0
    base_noise: float = 0.0
    base_velocity_noise: float = 0.0
    delay_ticks: int = 0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # the scenario's [sensors] section
            if getattr(self, f.name) < 0:
                raise SimulationError(f"sensors.{f.name} must be >= 0, got {getattr(self, f.name)}")


@dataclass(frozen=True)
class Push:
    """An external force on one body: ``force`` (N, world frame) at the body's CoM during
    [``start``, ``start + duration``) (s)."""

    force: tuple[float, float, float]
    start: float
    duration: float
    body: str

    def __post_init__(self) -> None:
        if self.duration <= 0.0 or self.start < 0.0:
            raise SimulationError("push start must be >= 0 s and duration > 0 s")
        if not np.all(np.isfinite(self.force)):
            raise SimulationError("push force must be finite")


@dataclass(frozen=True)
class ImuReading:
    """Base IMU: orientation quaternion (x, y, z, w), angular velocity and specific force (base frame)."""

    quaternion: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray


@dataclass(frozen=True)
class BodyContact:
    """The total contact wrench the environment applies to one robot body.

    Attributes:
        body: robot body (URDF link) name.
        env: names of the environment geoms touched (``floor``, ``wall``, ``seat``, ...).
        force: total force on the body (N, world frame).
        torque: total moment about the body frame origin (N m, world frame).
        points: number of contact points.
    """

    body: str
    env: tuple[str, ...]
    force: np.ndarray
    torque: np.ndarray
    points: int


@dataclass(frozen=True)
class SimState:
    """True simulator state at time ``t`` (s), Pinocchio convention."""

    t: float
    q: np.ndarray
    v: np.ndarray


class Simulator:
    """MuJoCo simulation of a robot in a scene, stepped at a control period with joint torques."""

    def __init__(
        self,
        robot: RobotModel,
        scene: Scene,
        *,
        physics: PhysicsConfig | None = None,
        sensors: SensorConfig | None = None,
        pushes: tuple[Push, ...] = (),
        control_dt: float = 0.001,
        seed: int = 0,
    ) -> None:
        """``seed`` draws the sensor noise (the run's seed)."""
        self.robot = robot
        self.seed = seed
        self.scene = scene
        self.physics = physics or PhysicsConfig()
        self.sensors = sensors or SensorConfig()
        self.xml = build_mjcf(robot, scene, self.physics)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        substeps = control_dt / self.physics.timestep
        if control_dt <= 0.0 or abs(substeps - round(substeps)) > 1e-9:
            raise SimulationError(f"control_dt {control_dt} must be a positive multiple of the timestep")
        self.control_dt = control_dt
        self.substeps = int(round(substeps))
        m = self.model
        self._qadr = np.array([m.joint(n).qposadr[0] for n in robot.joint_names])
        self._vadr = np.array([m.joint(n).dofadr[0] for n in robot.joint_names])
        self._act = np.array([m.actuator(n).id for n in robot.joint_names])
        self._base = m.body(m.joint(robot.model.names[1]).bodyid[0]).id
        self._robot_bodies = set(range(self._base, m.nbody))
        self.pushes = pushes
        self._push_bodies = []
        for push in pushes:
            try:
                self._push_bodies.append(m.body(push.body).id)
            except KeyError:
                raise SimulationError(f"push body {push.body!r} is not a body of the model") from None
        self._rng = np.random.default_rng(self.seed)
        self._history: deque[SimState] = deque(maxlen=self.sensors.delay_ticks + 1)
        self._sensor_adr = {n: m.sensor(n).adr[0] for n in ("imu_quat", "imu_gyro", "imu_acc")}
        self._bad_qacc = 0  # MuJoCo's count of bad-acceleration warnings: a rise means it reset the state

    # -- state conversions -------------------------------------------------------------------------------
    def qpos_from_pin(self, q: np.ndarray) -> np.ndarray:
        qpos = np.zeros(self.model.nq)
        qpos[:3] = q[:3]
        qpos[3:7] = (q[6], q[3], q[4], q[5])
        qpos[self._qadr] = q[7:]
        return qpos

    def qvel_from_pin(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qvel = np.zeros(self.model.nv)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([q[6], q[3], q[4], q[5]]))
        qvel[:3] = rot.reshape(3, 3) @ v[:3]
        qvel[3:6] = v[3:6]
        qvel[self._vadr] = v[6:]
        return qvel

    def _true_state(self) -> SimState:
        d = self.data
        q = np.empty(self.robot.nq)
        q[:3] = d.qpos[:3]
        q[3:7] = (d.qpos[4], d.qpos[5], d.qpos[6], d.qpos[3])
        q[7:] = d.qpos[self._qadr]
        v = np.empty(self.robot.nv)
        rot = d.xmat[self._base].reshape(3, 3)
        v[:3] = rot.T @ d.qvel[:3]
        v[3:6] = d.qvel[3:6]
        v[6:] = d.qvel[self._vadr]
        return SimState(t=float(d.time), q=q, v=v)

    def imu(self) -> ImuReading:
        """The base IMU's reading now (no controller reads it; MuJoCo computes it every step)."""
        s = self.data.sensordata
        a = self._sensor_adr
        quat = s[a["imu_quat"] : a["imu_quat"] + 4]
        return ImuReading(
            quaternion=np.array([quat[1], quat[2], quat[3], quat[0]]),
            gyro=s[a["imu_gyro"] : a["imu_gyro"] + 3].copy(),
            accelerometer=s[a["imu_acc"] : a["imu_acc"] + 3].copy(),
        )

    # -- public API --------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def state(self) -> SimState:
        """The true state now."""
        return self._true_state()

    @property
    def base_body(self) -> str:
        """The MuJoCo body of the floating base (the first body under the world)."""
        return str(self.model.body(1).name)

    def body_of_contact(self, contact: str) -> str:
        """The MuJoCo body (a URDF link) that carries the geom of a spec contact (``left_foot``, ...)."""
        try:
            return str(self.model.body(self.model.geom(contact).bodyid[0]).name)
        except KeyError:
            raise SimulationError(f"no contact {contact!r} in the model") from None

    def reset(self, q: np.ndarray, v: np.ndarray | None = None) -> SimState:
        """Put the robot at (q, v) (Pinocchio convention) at t = 0 with zero torque."""
        q = np.asarray(q, dtype=float)
        v = np.zeros(self.robot.nv) if v is None else np.asarray(v, dtype=float)
        if q.shape != (self.robot.nq,) or v.shape != (self.robot.nv,):
            raise SimulationError(f"initial state sizes {q.shape}, {v.shape} do not match the robot")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise SimulationError("initial state has NaN or Inf")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.qpos_from_pin(q)
        self.data.qvel[:] = self.qvel_from_pin(q, v)
        mujoco.mj_forward(self.model, self.data)
        self._bad_qacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        self._rng = np.random.default_rng(self.seed)
        self._history.clear()
        state = self._true_state()
        self._history.append(state)
        return state

    def step(self, tau: np.ndarray) -> SimState:
        """Apply joint torques ``tau`` (N m, joint order of the `RobotModel`) for one control period.

        Torques beyond the effort limits are clipped by the motors' control range, as on the robot.
        Raises `SimulationError` on a torque vector of the wrong size or with NaN/Inf.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.robot.n_joints,):
            raise SimulationError(f"torque vector has shape {tau.shape}, expected ({self.robot.n_joints},)")
        if not np.isfinite(tau).all():
            raise SimulationError("torque command has NaN or Inf")
        self.data.ctrl[self._act] = tau
        before = self.data.time
        for _ in range(self.substeps):
            self._apply_pushes()
            mujoco.mj_step(self.model, self.data)
        bad = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        if bad > self._bad_qacc or self.data.time < before:
            self._bad_qacc = bad
            raise SimulationError(
                f"the simulation diverged at t = {before:.3f} s (MuJoCo found NaN, Inf or huge accelerations and "
                "reset its state)"
            )
        state = self._true_state()
        if not (np.isfinite(state.q).all() and np.isfinite(state.v).all()):
            raise SimulationError(f"the simulation diverged at t = {state.t:.3f} s (NaN in the state)")
        self._history.append(state)
        return state

    def measure(self) -> SimState:
        """What the sensors report now: the state of ``delay_ticks`` ticks ago, with noise."""
        state = self._history[0]
        c, rng = self.sensors, self._rng
        if not (c.joint_position_noise or c.joint_velocity_noise or c.base_noise or c.base_velocity_noise):
            return state
        q, v = state.q.copy(), state.v.copy()
        q[:3] += rng.normal(0.0, c.base_noise, 3)
        if c.base_noise:
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, rng.normal(0.0, 1.0, 3), rng.normal(0.0, c.base_noise))
            wxyz = np.array([q[6], q[3], q[4], q[5]])
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, wxyz, dq)
            q[3:7] = (out[1], out[2], out[3], out[0])
        q[7:] += rng.normal(0.0, c.joint_position_noise, q.size - 7)
        v[:6] += rng.normal(0.0, c.base_velocity_noise, 6)
        v[6:] += rng.normal(0.0, c.joint_velocity_noise, v.size - 6)
        return SimState(t=state.t, q=q, v=v)

    def _apply_pushes(self) -> None:
        xfrc = self.data.xfrc_applied
        xfrc[:] = 0.0
        t = self.data.time + 1e-9  # the clock accumulates steps: do not lose a step to rounding
        for push, body in zip(self.pushes, self._push_bodies, strict=True):
            if push.start <= t < push.start + push.duration:
                xfrc[body, :3] += push.force

    def _robot_env_contacts(self) -> list[tuple[int, int, int, float]]:
        """(contact index, robot body, environment geom, sign) of each robot-environment contact point; the
        sign turns MuJoCo's force on geom2 into the force on the robot body."""
        m, d = self.model, self.data
        out = []
        for i in range(d.ncon):
            con = d.contact[i]
            b1, b2 = int(m.geom_bodyid[con.geom1]), int(m.geom_bodyid[con.geom2])
            if b1 in self._robot_bodies and b2 not in self._robot_bodies:
                out.append((i, b1, int(con.geom2), -1.0))
            elif b2 in self._robot_bodies and b1 not in self._robot_bodies:
                out.append((i, b2, int(con.geom1), 1.0))
        return out

    def deepest_penetration(self) -> tuple[float, str]:
        """The deepest robot-environment contact now: (how far the robot body is inside the environment (m),
        that body's name); (0, "") when nothing touches."""
        depth, body = 0.0, ""
        for i, b, _, _ in self._robot_env_contacts():
            if -self.data.contact[i].dist > depth:
                depth, body = -float(self.data.contact[i].dist), self.model.body(b).name
        return depth, body

    def touching_bodies(self) -> frozenset[str]:
        """Names of the robot bodies touching the environment now (cheap: no forces computed)."""
        return frozenset(self.model.body(b).name for _, b, _, _ in self._robot_env_contacts())

    def contacts(self) -> list[BodyContact]:
        """Contact wrenches that the environment applies to each robot body now."""
        m, d = self.model, self.data
        per_body: dict[int, tuple[set[str], np.ndarray, np.ndarray, int]] = {}
        local = np.zeros(6)
        for i, body, env_geom, sign in self._robot_env_contacts():
            con = d.contact[i]
            mujoco.mj_contactForce(m, d, i, local)
            force = sign * con.frame.reshape(3, 3).T @ local[:3]  # MuJoCo's force acts on geom2
            arm = con.pos - d.xpos[body]
            envs, f, tq, n = per_body.get(body, (set(), np.zeros(3), np.zeros(3), 0))
            envs.add(m.geom(env_geom).name)
            per_body[body] = (envs, f + force, tq + np.cross(arm, force), n + 1)
        return [
            BodyContact(body=m.body(b).name, env=tuple(sorted(envs)), force=f, torque=tq, points=n)
            for b, (envs, f, tq, n) in sorted(per_body.items())
        ]
