"""The MuJoCo model, generated at run time from the same URDF as the control model.

The body tree is written from the Pinocchio model of `RobotModel` (locked joints already removed), so the two
models share kinematics and inertias by construction, and the consistency tests check that they agree.

What is simulated, and nothing else:

- one free joint on the base; one hinge per actuated joint with the URDF's position range enforced as a
  joint limit, the URDF's viscous damping and Coulomb friction (``frictionloss``) scaled by
  `PhysicsConfig.joint_friction_scale`, and the spec's armature;
- one torque motor per actuated joint: gear 1, control range = the URDF effort limit. No position or
  velocity servo, no equality constraint, no weld;
- collision primitives only: one box per foot sole matching the spec's rectangle (its bottom face is the
  sole plane), one sphere per hand contact point, and on every other link the URDF's collision shapes, meshes
  replaced by the box MuJoCo fits to their bounding box (``fitaabb``; a capsule for the spec's
  ``collision_capsule_links``). Robot geoms collide with the
  environment, never with each other (self-collision off: with the URDF's meshes the robot locks on itself);
- visual meshes from the URDF, which never collide and carry no mass.

Contact model (documented defaults of `PhysicsConfig`): elliptic friction cones, i.e. Coulomb's round cone
|f_t| <= mu f_n, ``condim`` 3 (sliding friction; a sole's four corner contacts make its torsional friction),
``solref = (0.004, 1)`` (a 4 ms critically damped contact: stiff enough that 45 kg on a sole sinks about a
millimetre, and at least twice the 1 ms timestep as MuJoCo requires), ``solimp = (0.99, 0.999, 0.001)``:
MuJoCo's soft contacts let a loaded contact creep, and this impedance keeps the creep of a hand pushing on a
wall under 2 mm in 5 s (MuJoCo's default (0.9, 0.95) lets it creep 6 mm). The friction of a contact is the
environment geom's (robot geoms have lower priority), so the scene config alone sets it. The integrator is
``implicitfast`` at 1 ms.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from upright.errors import SimulationError
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.robots.spec import SoleSpec
from upright.sim.meshes import file_axes, readable_by_mujoco, triangles
from upright.sim.scene import CHAIR_LEG, ChairScene, Scene, WallScene

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1  # robot geoms touch env geoms only
ENV_CONTYPE, ENV_CONAFFINITY = 1, 2
SOLE_THICKNESS = 0.02  # m, height of the sole box above the sole plane


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation parameters of the generated model.

    Attributes:
        timestep: physics step (s), at most 1 ms.
        solref: contact (time constant s, damping ratio).
        solimp: contact impedance (dmin, dmax, width m).
        joint_friction_scale: factor on the URDF's joint damping and Coulomb friction (0 removes them).
        mass_scale: factor on every simulated body's mass and inertia; the control model keeps the nominal
            values, so this is a model error the controller must cope with.
        link_mass_spread: each body's mass and inertia are further scaled by its own factor, drawn uniformly
            from [1 - spread, 1 + spread] (a model error that also moves the whole-body CoM).
        link_com_spread: each body's CoM is shifted by its own vector (m, body frame), each component drawn
            uniformly from [-spread, spread]; the rotational inertia about the CoM is kept.
        perturbation_seed: seeds both draws (bodies in the order of the Pinocchio joints), so a perturbed model
            is a pure function of the config.
    """

    timestep: float = 0.001
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    joint_friction_scale: float = 1.0
    mass_scale: float = 1.0
    link_mass_spread: float = 0.0
    link_com_spread: float = 0.0
    perturbation_seed: int = 0

    def __post_init__(self) -> None:
        if not (0.0 < self.timestep <= 0.001):
            raise SimulationError(f"physics.timestep must be in (0, 0.001] s, got {self.timestep}")
        if self.solref[0] < 2.0 * self.timestep:
            raise SimulationError("physics.solref time constant must be at least twice the timestep")
        if self.joint_friction_scale < 0.0 or self.mass_scale <= 0.0:
            raise SimulationError("physics.joint_friction_scale must be >= 0 and mass_scale > 0")
        if not (0.0 <= self.link_mass_spread < 1.0 and self.link_com_spread >= 0.0):
            raise SimulationError("physics.link_mass_spread must be in [0, 1) and link_com_spread >= 0")

    def link_perturbations(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The factors on the masses (n,) and the CoM shifts (n, 3) (m) of ``n`` bodies, drawn from the seed."""
        rng = np.random.default_rng(self.perturbation_seed)
        factors = rng.uniform(1.0 - self.link_mass_spread, 1.0 + self.link_mass_spread, n)
        shifts = rng.uniform(-self.link_com_spread, self.link_com_spread, (n, 3))
        return factors, shifts


def _fmt(values: Any) -> str:
    """Numbers as an MJCF attribute: space-separated, 9 significant digits."""
    return " ".join(f"{float(x):.9g}" for x in np.ravel(values))


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


def _set_pose(element: ET.Element, placement: pin.SE3) -> None:
    element.set("pos", _fmt(placement.translation))
    element.set("quat", _fmt(_quat_wxyz(placement.rotation)))


def _is_mesh(obj: pin.GeometryObject) -> bool:
    """A triangle mesh Pinocchio loaded from a file (a coal BVH model), not a primitive shape."""
    return type(obj.geometry).__name__.startswith("BVHModel")


_AXES = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}


class MjcfBuilder:
    """Writes the MJCF of a robot in a scene. `xml` is the document; `build` returns it as a string."""

    def __init__(self, robot: RobotModel, scene: Scene, physics: PhysicsConfig | None = None) -> None:
        if len(robot.geometry) != 2:
            raise SimulationError("RobotModel must be built with with_geometry=True to generate MJCF")
        self.robot = robot
        self.scene = scene
        self.physics = physics or PhysicsConfig()
        self.root = ET.Element("mujoco", model=f"upright-{robot.spec.name}-{scene.kind}")
        self._assets = ET.SubElement(self.root, "asset")
        self._mesh_names: dict[tuple[str, str], str] = {}
        self._write_options()
        world = ET.SubElement(self.root, "worldbody")
        self._write_scene(world)
        self._bodies: dict[int, ET.Element] = {}
        self._write_robot(world)
        self._write_actuators_and_sensors()

    # -- header ------------------------------------------------------------------------------------------
    def _write_options(self) -> None:
        p = self.physics
        ET.SubElement(
            self.root,
            "compiler",
            angle="radian",
            inertiafromgeom="false",
            fitaabb="true",
            autolimits="true",
            balanceinertia="true",
        )
        option = ET.SubElement(
            self.root,
            "option",
            timestep=f"{p.timestep:.9g}",
            integrator="implicitfast",
            cone=self.scene.friction_cone,
            gravity=f"0 0 {-GRAVITY:g}",
        )
        ET.SubElement(option, "flag", energy="enable")
        visual = ET.SubElement(self.root, "visual")
        ET.SubElement(visual, "global", offwidth="1280", offheight="720")
        ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.6 0.6 0.6")
        default = ET.SubElement(self.root, "default")
        ET.SubElement(default, "geom", solref=_fmt(p.solref), solimp=_fmt(p.solimp), condim="3")
        ET.SubElement(
            self._assets,
            "texture",
            name="grid",
            type="2d",
            builtin="checker",
            width="512",
            height="512",
            rgb1="0.82 0.84 0.86",
            rgb2="0.7 0.72 0.75",
        )
        ET.SubElement(self._assets, "material", name="floor", texture="grid", texrepeat="8 8")
        ET.SubElement(
            self._assets,
            "texture",
            name="sky",
            type="skybox",
            builtin="gradient",
            width="256",
            height="256",
            rgb1="0.55 0.7 0.85",
            rgb2="0.15 0.18 0.22",
        )
        ET.SubElement(self._assets, "material", name="furniture", rgba="0.62 0.5 0.38 1")
        ET.SubElement(self._assets, "material", name="wall", rgba="0.85 0.82 0.75 1")

    # -- environment -------------------------------------------------------------------------------------
    def _env_geom(self, parent: ET.Element, name: str, friction: float, **attrs: str) -> None:
        ET.SubElement(
            parent,
            "geom",
            attrib={
                "name": name,
                "contype": str(ENV_CONTYPE),
                "conaffinity": str(ENV_CONAFFINITY),
                "priority": "1",
                "friction": f"{friction:.9g} 0.005 0.0001",
                **attrs,
            },
        )

    def _write_scene(self, world: ET.Element) -> None:
        s = self.scene
        ET.SubElement(world, "light", name="key", pos="1.5 -2 3.5", dir="-0.4 0.5 -1", diffuse="0.5 0.5 0.5")
        self._env_geom(world, "floor", s.floor_friction, type="plane", size="6 6 0.1", material="floor")
        if isinstance(s, WallScene):
            centre = (s.wall_distance + 0.5 * s.wall_thickness, 0.0, 0.5 * s.wall_height)
            half = (0.5 * s.wall_thickness, 0.5 * s.wall_width, 0.5 * s.wall_height)
            self._env_geom(
                world, "wall", s.hand_friction, type="box", pos=_fmt(centre), size=_fmt(half), material="wall"
            )
        elif isinstance(s, ChairScene):
            self._write_chair(world, s)

    def _write_chair(self, world: ET.Element, s: ChairScene) -> None:
        """A seat slab on four legs (the space under its front stays free for the heels and calves) and, when
        asked, two armrest bars, each on a post at its back end."""
        half_leg = 0.5 * CHAIR_LEG
        slab_half = (0.5 * s.seat_depth, 0.5 * s.seat_width, 0.5 * s.seat_thickness)
        # the slab turned about y by the tilt: its local +x (forward) points down by seat_tilt
        cos, sin = math.cos(s.tilt), math.sin(s.tilt)
        slab_centre = (
            s.seat_front - slab_half[0] * cos - slab_half[2] * sin,
            0.0,
            s.seat_height + slab_half[0] * sin - slab_half[2] * cos,
        )
        self._env_geom(
            world,
            "seat",
            s.seat_friction,
            type="box",
            pos=_fmt(slab_centre),
            size=_fmt(slab_half),
            euler=_fmt((0.0, s.tilt, 0.0)),
            material="furniture",
        )
        for fb, x in (("front", s.seat_front - half_leg), ("back", s.seat_back + half_leg)):
            leg_half_height = 0.5 * (s.seat_top(x) - s.seat_thickness / cos)  # up to the slab's underside
            for side, sign in (("left", 1.0), ("right", -1.0)):
                self._env_geom(
                    world,
                    f"chair_leg_{fb}_{side}",
                    s.seat_friction,
                    type="box",
                    pos=_fmt((x, sign * (0.5 * s.seat_width - half_leg), leg_half_height)),
                    size=_fmt((half_leg, half_leg, leg_half_height)),
                    material="furniture",
                )
        if not s.armrests:
            return
        bar_half = (0.5 * s.armrest_length, 0.5 * s.armrest_width, 0.5 * CHAIR_LEG)
        post_half_height = 0.5 * (s.armrest_height - CHAIR_LEG)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            y = sign * 0.5 * s.armrest_spacing
            centre = (s.armrest_front - bar_half[0], y, s.armrest_height - bar_half[2])
            self._env_geom(
                world,
                f"armrest_{side}",
                s.hand_friction,
                type="box",
                pos=_fmt(centre),
                size=_fmt(bar_half),
                material="furniture",
            )
            post = (s.armrest_back + half_leg, y, post_half_height)
            self._env_geom(
                world,
                f"armrest_post_{side}",
                s.seat_friction,
                type="box",
                pos=_fmt(post),
                size=_fmt((half_leg, 0.5 * s.armrest_width, post_half_height)),
                material="furniture",
            )

    # -- robot -------------------------------------------------------------------------------------------
    def body_name(self, joint_id: int) -> str:
        """The MuJoCo body of a Pinocchio joint: the URDF link that the joint moves."""
        model = self.robot.model
        for frame in model.frames:
            if frame.type == pin.FrameType.BODY and frame.parentJoint == joint_id:
                return str(frame.name)
        raise SimulationError(f"joint {model.names[joint_id]} has no body frame")

    def _write_robot(self, world: ET.Element) -> None:
        robot = self.robot
        model = robot.model
        factors, shifts = self.physics.link_perturbations(model.njoints - 1)
        for jid in range(1, model.njoints):
            parent = world if jid == 1 else self._bodies[model.parents[jid]]
            body = ET.SubElement(parent, "body", name=self.body_name(jid))
            if jid == 1:
                body.set("pos", "0 0 1")
                ET.SubElement(body, "freejoint", name=model.names[jid])
                ET.SubElement(body, "site", name="imu", pos="0 0 0", size="0.01")
            else:
                _set_pose(body, model.jointPlacements[jid])
                self._write_hinge(body, jid)
            inertia = model.inertias[jid]
            scale = self.physics.mass_scale * factors[jid - 1]
            ic = inertia.inertia * scale
            ET.SubElement(
                body,
                "inertial",
                pos=_fmt(inertia.lever + shifts[jid - 1]),
                mass=f"{inertia.mass * scale:.9g}",
                fullinertia=_fmt([ic[0, 0], ic[1, 1], ic[2, 2], ic[0, 1], ic[0, 2], ic[1, 2]]),
            )
            self._bodies[jid] = body
        visual, collision = robot.geometry
        for obj in visual.geometryObjects:
            self._write_visual(obj)
        replaced = {name for hand in robot.spec.hands for name in hand.replaces_collision_of}
        replaced |= {sole.parent_link for sole in robot.spec.soles}
        replaced |= set(robot.spec.collision_skip_links)
        for obj in collision.geometryObjects:
            if model.frames[obj.parentFrame].name not in replaced:
                self._write_collision(obj)
        for name, spec in robot.contact_specs.items():
            self._write_contact_geom(name, spec)

    def _write_hinge(self, body: ET.Element, jid: int) -> None:
        model = self.robot.model
        jmodel = model.joints[jid]
        short = jmodel.shortname()
        if short in _AXES:
            axis = np.array(_AXES[short], dtype=float)
        elif short == "JointModelRevoluteUnaligned":
            axis = np.array(jmodel.extract().axis, dtype=float)
        else:
            raise SimulationError(f"joint {model.names[jid]}: type {short} is not supported")
        iq, iv = jmodel.idx_q, jmodel.idx_v
        f = self.physics.joint_friction_scale
        ET.SubElement(
            body,
            "joint",
            name=model.names[jid],
            type="hinge",
            axis=_fmt(axis),
            range=_fmt([model.lowerPositionLimit[iq], model.upperPositionLimit[iq]]),
            armature=f"{model.armature[iv]:.9g}",
            damping=f"{model.damping[iv] * f:.9g}",
            frictionloss=f"{model.friction[iv] * f:.9g}",
        )

    def _mesh(self, obj: pin.GeometryObject) -> str:
        """The asset name of ``obj``'s mesh: the file itself when MuJoCo reads its format, else its triangles
        as Pinocchio loaded them, written inline in the link's z-up metres (`upright.sim.meshes`)."""
        key = (str(obj.meshPath), _fmt(obj.meshScale))
        if key not in self._mesh_names:
            name = f"mesh{len(self._mesh_names)}_{Path(obj.meshPath).stem}"
            if readable_by_mujoco(obj.meshPath):
                ET.SubElement(self._assets, "mesh", name=name, file=str(obj.meshPath), scale=key[1])
            else:
                axes = file_axes(obj.meshPath)
                vertices, faces = triangles(obj.geometry)
                vertices = axes.unit * vertices @ axes.rotation.T
                ET.SubElement(self._assets, "mesh", name=name, vertex=_fmt(vertices.ravel()), face=_fmt(faces.ravel()))
            self._mesh_names[key] = name
        return self._mesh_names[key]

    def _write_visual(self, obj: pin.GeometryObject) -> None:
        if not _is_mesh(obj):
            return
        geom = ET.SubElement(
            self._bodies[obj.parentJoint],
            "geom",
            name=f"vis_{obj.name}",
            type="mesh",
            mesh=self._mesh(obj),
            contype="0",
            conaffinity="0",
            group="2",
            mass="0",
        )
        color = np.array(obj.meshColor, dtype=float)
        if np.allclose(color[:3], 0.0) or np.allclose(color[:3], 0.9):  # unset, pure black or near white: gray
            color = np.array([0.55, 0.57, 0.6, 1.0])
        geom.set("rgba", _fmt(color))
        _set_pose(geom, obj.placement)

    def _robot_geom(self, parent: ET.Element, name: str, **attrs: str) -> ET.Element:
        return ET.SubElement(
            parent,
            "geom",
            attrib={
                "name": name,
                "contype": str(ROBOT_CONTYPE),
                "conaffinity": str(ROBOT_CONAFFINITY),
                "group": "3",
                "mass": "0",
                "friction": "0.1 0.005 0.0001",
                "rgba": "0.9 0.4 0.2 0.4",
                **attrs,
            },
        )

    def _write_collision(self, obj: pin.GeometryObject) -> None:
        shape = obj.geometry
        kind = type(shape).__name__
        parent = self._bodies[obj.parentJoint]
        if _is_mesh(obj):
            link = self.robot.model.frames[obj.parentFrame].name
            fitted = "capsule" if link in self.robot.spec.collision_capsule_links else "box"
            geom = self._robot_geom(parent, f"col_{obj.name}", type=fitted, mesh=self._mesh(obj))
        elif kind == "Box":
            geom = self._robot_geom(parent, f"col_{obj.name}", type="box", size=_fmt(shape.halfSide))
        elif kind == "Sphere":
            geom = self._robot_geom(parent, f"col_{obj.name}", type="sphere", size=f"{shape.radius:.9g}")
        elif kind == "Cylinder":
            geom = self._robot_geom(
                parent, f"col_{obj.name}", type="cylinder", size=_fmt([shape.radius, shape.halfLength])
            )
        elif kind == "Capsule":
            geom = self._robot_geom(
                parent, f"col_{obj.name}", type="capsule", size=_fmt([shape.radius, shape.halfLength])
            )
        else:
            raise SimulationError(f"collision shape {kind} of {obj.name} is not supported")
        _set_pose(geom, obj.placement)

    def _write_contact_geom(self, name: str, spec: object) -> None:
        model = self.robot.model
        frame = model.frames[model.getFrameId(name)]
        parent = self._bodies[frame.parentJoint]
        if isinstance(spec, SoleSpec):
            cx, cy = spec.centre
            lx, ly = spec.size
            centre = frame.placement * pin.SE3(np.eye(3), np.array([cx, cy, 0.5 * SOLE_THICKNESS]))
            geom = self._robot_geom(parent, name, type="box", size=_fmt([0.5 * lx, 0.5 * ly, 0.5 * SOLE_THICKNESS]))
            _set_pose(geom, centre)
        else:
            geom = self._robot_geom(parent, name, type="sphere", size=f"{spec.radius:.9g}")  # type: ignore[attr-defined]
            _set_pose(geom, frame.placement)
        geom.set("rgba", "0.2 0.5 0.9 0.8")
        ET.SubElement(parent, "site", name=name, pos=_fmt(frame.placement.translation), size="0.01")

    def _write_actuators_and_sensors(self) -> None:
        robot = self.robot
        actuators = ET.SubElement(self.root, "actuator")
        for name, limit in zip(robot.joint_names, robot.effort_limit, strict=True):
            ET.SubElement(
                actuators,
                "motor",
                name=name,
                joint=name,
                gear="1",
                ctrlrange=_fmt([-limit, limit]),
                ctrllimited="true",
            )
        sensors = ET.SubElement(self.root, "sensor")
        ET.SubElement(sensors, "framequat", name="imu_quat", objtype="site", objname="imu")
        ET.SubElement(sensors, "gyro", name="imu_gyro", site="imu")
        ET.SubElement(sensors, "accelerometer", name="imu_acc", site="imu")

    def build(self) -> str:
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="unicode")


def build_mjcf(robot: RobotModel, scene: Scene, physics: PhysicsConfig | None = None) -> str:
    """The MJCF document (a string) of ``robot`` in ``scene``."""
    return MjcfBuilder(robot, scene, physics).build()


def with_keyframe(xml: str, name: str, qpos: np.ndarray) -> str:
    """``xml`` with a ``<keyframe><key name=NAME qpos=...>`` (MuJoCo's coordinates, zero velocity): the posture
    MuJoCo's viewer resets to (its "Key" slider, or ``mj_resetDataKeyframe``)."""
    root = ET.fromstring(xml)
    keyframes = root.find("keyframe")
    if keyframes is None:
        keyframes = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframes, "key", name=name, qpos=" ".join(f"{x:.17g}" for x in qpos))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
