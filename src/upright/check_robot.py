"""`upright check-robot NAME`: what a humanoid's spec must pass before any scenario is worth running.

Four checks, each a pass/fail with its figure:

1. **models agree**: Pinocchio (the control model) and MuJoCo (the physics) built from the same URDF and spec
   have the same total mass, CoM, mass matrix, gravity torques and contact-frame Jacobians at random
   configurations (relative error <= 1e-6). MuJoCo's free joint has its linear velocity in the world frame and
   Pinocchio's in the base frame: with ``T = diag(R^T, I)``, ``M_mj = T^T M T``, ``J_mj = J T``, ``g_mj = T^T g``.
2. **frames**: at the standing pose both sole frames are level, the left sole and hand on the +y side, and in
   MuJoCo the robot 1 mm lower touches the floor with exactly its two feet, 1 mm higher with nothing: the sole
   frames lie on the soles' bottom.
3. **stands**: the paper's WBC (both feet as contacts, the standing pose as reference) holds the standing pose
   on the floor in MuJoCo for ``duration`` seconds: the CoM stays within 1 cm, the feet flat (< 1 degree), no
   QP fallback.
4. **wall leans**: the static feasibility of wall leans (the starts of a ``wall`` scenario scaled to the
   robot's size), one row per CoM offset beyond the toes' usable edge: held, or the limit that refuses it. It
   passes when at least one lean beyond the toes holds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from upright.control.balance import BalanceController, foot_contacts
from upright.control.contacts import SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcConfig, WbcReference
from upright.model import RobotModel, tilt_from_vertical
from upright.run import simulate
from upright.sim.scene import FloorScene, WallScene
from upright.sim.simulator import Simulator
from upright.video import FRAMED_COM_HEIGHT

CONSISTENCY_RTOL = 1e-6
CONSISTENCY_CONFIGS = 10
HOLD_COM_DRIFT = 0.01  # m
HOLD_FOOT_TILT = 1.0  # deg
LEAN_OFFSETS = (0.02, 0.05, 0.08, 0.11)  # m beyond the toes' usable edge (x_cor), Talos's wall start at 0.13


@dataclass(frozen=True)
class Check:
    """One check's verdict, its figure in words, and any table rows it printed."""

    name: str
    passed: bool
    figure: str
    rows: tuple[str, ...] = ()


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-12)


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A configuration with joints uniform within their limits, a random base pose, and a random velocity."""
    q = pin.neutral(robot.model)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(robot.position_lower, robot.position_upper)
    return q, rng.normal(0.0, 1.0, robot.nv)


def model_errors(robot: RobotModel, sim: Simulator, configs: int = CONSISTENCY_CONFIGS) -> dict[str, float]:
    """The worst relative errors between Pinocchio and MuJoCo over ``configs`` random configurations: total
    mass, CoM, mass matrix, gravity torques, contact Jacobians; and the largest contact-site position error (m)."""
    m, d = sim.model, sim.data
    worst = {"mass": abs(float(np.sum(m.body_mass)) - robot.mass) / robot.mass, "com": 0.0, "M": 0.0, "g": 0.0}
    worst |= {"J": 0.0, "site": 0.0}
    rng = np.random.default_rng(7)
    gravity_data = robot.model.createData()
    for _ in range(configs):
        q, _ = random_state(robot, rng)
        d.qpos[:] = sim.qpos_from_pin(q)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        terms = robot.update(q, np.zeros(robot.nv))
        t = np.eye(robot.nv)
        t[:3, :3] = terms.base_rotation.T
        worst["com"] = max(worst["com"], _rel_err(d.subtree_com[0], terms.com))
        mass_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, mass_mj)
        worst["M"] = max(worst["M"], _rel_err(mass_mj, t.T @ terms.mass_matrix @ t))
        gravity = pin.computeGeneralizedGravity(robot.model, gravity_data, q)
        worst["g"] = max(worst["g"], _rel_err(d.qfrc_bias, t.T @ gravity))
        for name, contact in terms.contacts.items():
            jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jacp, jacr, m.site(name).id)
            jac_mj = np.vstack([jacp, jacr])[: contact.jacobian.shape[0]]
            worst["J"] = max(worst["J"], _rel_err(jac_mj, contact.jacobian @ t))
            worst["site"] = max(worst["site"], float(np.abs(d.site(name).xpos - contact.position).max()))
    return worst


def check_models(robot: RobotModel) -> Check:
    errors = model_errors(robot, Simulator(robot, FloorScene()))
    figure = ", ".join(f"{k} {v:.1e}" for k, v in errors.items())
    return Check("models agree", max(errors.values()) <= CONSISTENCY_RTOL, f"worst relative errors: {figure}")


def check_frames(robot: RobotModel) -> Check:
    q = robot.standing_configuration()
    left, right = robot.spec.soles
    lp, rp = robot.frame_placement(q, left.name), robot.frame_placement(q, right.name)
    tilt = max(tilt_from_vertical(p.rotation) for p in (lp, rp))
    height = max(abs(lp.translation[2]), abs(rp.translation[2]))
    hands = [robot.frame_placement(q, h.name).translation[1] for h in robot.spec.hands]
    sim = Simulator(robot, FloorScene())
    up = np.eye(len(q))[2] * 0.001
    sim.reset(q - up)  # 1 mm into the floor: the feet, and only they, touch it
    touching = sorted(sim.touching_bodies())
    sim.reset(q + up)  # 1 mm above: nothing touches (else the sole frames are not at the soles' bottom)
    above = sorted(sim.touching_bodies())
    feet = sorted({sim.body_of_contact(s.name) for s in robot.spec.soles})
    sides = lp.translation[1] > rp.translation[1] and hands[0] > hands[1]
    passed = tilt < 0.5 and height < 1e-6 and sides and touching == feet and not above
    figure = (
        f"soles tilted {tilt:.2f} deg; left sole/hand at +y: {sides}; touching the floor 1 mm lower: "
        f"{', '.join(touching) or 'nothing'}; 1 mm higher: {', '.join(above) or 'nothing'}"
    )
    return Check("frames", passed, figure)


def check_stands(robot: RobotModel, duration: float = 5.0) -> Check:
    sim = Simulator(robot, FloorScene())
    q0 = robot.standing_configuration()
    sim.reset(q0)
    wbc = PassivityWbc(robot, WbcConfig())  # the [wbc] defaults, scaled to the robot
    for contact in foot_contacts(robot, 0.8, SurfaceContactConfig(cop_margin=foot_cop_margin(robot))):
        wbc.add_contact(contact)
    terms = robot.update(q0, np.zeros(robot.nv))
    reference = WbcReference.hold(terms.com, terms.base_rotation, q0[7:])
    controller = BalanceController(wbc, lambda t: reference)
    run = simulate(sim, robot, controller, duration)
    drift = float(np.linalg.norm(run.com - terms.com, axis=1).max())
    feet = [s.name for s in robot.spec.soles]
    tilt = max(
        tilt_from_vertical(robot.frame_placement(qk, name).rotation)
        for qk in run.q[:: max(1, len(run.q) // 50)]
        for name in feet
    )
    fallbacks = sum(tick.status != "optimal" for tick in controller.history)
    held = len(run.t) == int(round(duration / sim.control_dt))
    passed = held and drift < HOLD_COM_DRIFT and tilt < HOLD_FOOT_TILT and fallbacks == 0
    figure = (
        f"{run.t[-1] + sim.control_dt:.1f} s: CoM drift {1000 * drift:.1f} mm, feet tilt {tilt:.2f} deg, "
        f"{fallbacks} QP fallbacks, peak torque {max(t.max_torque_ratio for t in controller.history):.2f} of the limit"
    )
    return Check("stands", passed, figure)


def foot_cop_margin(robot: RobotModel) -> float:
    """The CoP margin inside the soles (m): Talos's 3 cm, at most 22.5 % of the sole's width as on Talos."""
    return round(min(0.03, 0.225 * min(robot.spec.soles[0].size)), 3)


def lean_overrides(robot: RobotModel, offset: float) -> list[str]:
    """The ``wall`` scenario's start scaled to the robot: wall distance, hand height and spacing by the standing
    CoM height over Talos's, the CoM ``offset`` beyond the toes' usable edge (x_cor)."""
    scale = robot.standing_com_height / FRAMED_COM_HEIGHT
    return [
        f"robot.name={robot.spec.name}",
        f"scene.wall_distance={0.975 * scale:.3f}",
        f"initial.hand_height={1.25 * scale:.3f}",
        f"initial.hand_spacing={0.6 * scale:.3f}",
        f"initial.com_x={robot.spec.soles[0].x_cor + offset:.3f}",
        f"contact.feet.cop_margin={foot_cop_margin(robot):.3f}",
    ]


def check_wall_leans(robot: RobotModel) -> Check:
    from upright.scenarios import load_scenario
    from upright.scenarios.build import held_posture, scene_of
    from upright.scenarios.config import InfeasibleStart

    rows, held = [], 0
    for offset in LEAN_OFFSETS:
        scenario = load_scenario("wall", lean_overrides(robot, offset))
        scene = scene_of(scenario)
        assert isinstance(scene, WallScene)  # the `wall` scenario's
        start = f"CoM {scenario.initial.com_x:.3f} m, wall {scene.wall_distance:.3f} m"
        try:
            held_posture(robot, scenario, scene)
        except InfeasibleStart as exc:
            rows.append(f"{start}: refused: {str(exc).removeprefix(scenario.name + ': ')}")
            continue
        held += 1
        rows.append(f"{start}: holds at rest")
    return Check("wall leans", held > 0, f"{held} of {len(LEAN_OFFSETS)} leans hold at rest", tuple(rows))


CHECKS: tuple[Callable[[RobotModel], Check], ...] = (check_models, check_frames, check_stands, check_wall_leans)


def check_robot(robot: RobotModel, on_check: Callable[[Check], None] | None = None) -> list[Check]:
    """Run every check of the module docstring; ``on_check`` sees each as it is done."""
    results = []
    for check in CHECKS:
        result = check(robot)
        if on_check is not None:
            on_check(result)
        results.append(result)
    return results
