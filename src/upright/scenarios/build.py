"""From a `Scenario` to the objects of one run: robot, initial posture (checked), simulator, controller."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from upright.control.balance import foot_contacts, hand_contacts, seat_contacts
from upright.control.standup import StandUp
from upright.control.wbc import PassivityWbc, WbcReference
from upright.control.wrench_qp import QpStatus
from upright.metrics import MAX_TILT_FALL, tilt_degrees
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.posture import PostureError, PostureSolution, chair_sit_posture, wall_lean_posture
from upright.robots import get_robot_spec
from upright.robots.spec import SoleSpec
from upright.scenarios.config import HAND_SEARCH_STEP, InfeasibleStart, Scenario, ScenarioError
from upright.sim.mjcf import PhysicsConfig
from upright.sim.scene import ChairScene, WallScene
from upright.sim.simulator import Push, Simulator

WALL_NORMAL = np.array([-1.0, 0.0, 0.0])
ARMREST_NORMAL = np.array([0.0, 0.0, 1.0])


@dataclass
class Built:
    """The pieces of one run; ``notes``: what the set-up changed from the scenario as written, for the user
    (e.g. where on the armrests the hands went)."""

    scenario: Scenario
    robot: RobotModel
    q0: np.ndarray
    sim: Simulator
    controller: StandUp
    notes: tuple[str, ...] = ()


def _wbc(robot: RobotModel, s: Scenario, scene: WallScene | ChairScene, q0: np.ndarray) -> PassivityWbc:
    """A WBC with the scenario's initial contacts in the posture ``q0``: both feet and both hands, on the wall
    or on the armrests; on a chair also the seat surfaces (the backs of the thighs), as far as they lie on it."""
    c = s.contact  # the limits are the controller's, the frictions the surfaces'
    contacts = foot_contacts(robot, scene.floor_friction, c.feet)
    if isinstance(scene, ChairScene):
        surfaces = seat_surfaces_on_the_chair(robot, q0, s, scene)
        contacts += hand_contacts(robot, ARMREST_NORMAL, scene.hand_friction, c.hands)
        contacts += seat_contacts(robot, scene.seat_friction, c.seat, surfaces)
    else:
        contacts += hand_contacts(robot, WALL_NORMAL, scene.hand_friction, c.hands)
    wbc = PassivityWbc(robot, s.wbc)
    for contact in contacts:
        wbc.add_contact(contact)
    return wbc


def _controller(robot: RobotModel, q0: np.ndarray, s: Scenario, scene: WallScene | ChairScene) -> StandUp:
    return StandUp(
        robot,
        _wbc(robot, s, scene, q0),
        q0,
        s.strategy,
        observer=s.observer,
        cam=s.cam,
        arm_swing=s.arm_swing,
    )


def check_static_feasibility(robot: RobotModel, q0: np.ndarray, s: Scenario, scene: WallScene | ChairScene) -> None:
    """Refuse an initial posture that the contacts and torque limits cannot hold at rest, naming the limit."""
    wbc = _wbc(robot, s, scene, q0)
    terms = robot.update(q0, np.zeros(robot.nv))
    result = wbc.command(terms, WbcReference.hold(terms.com, terms.base_rotation, q0[7:]), 0.0)
    error = result.qp.com_wrench - result.desired_wrench
    weight = robot.mass * GRAVITY
    if (
        result.qp.status is QpStatus.OPTIMAL
        and np.linalg.norm(error[:3]) < 0.02 * weight
        and np.linalg.norm(error[3:]) < 2.0
    ):
        return
    at_limit = [robot.joint_names[i] for i in np.flatnonzero(np.abs(result.tau) >= wbc.tau_limit * (1 - 1e-6))]
    normals = {
        h.name: wbc.contacts[h.name].normal_force(result.qp.wrenches[h.name], np.eye(3))
        for h in robot.spec.hands
        if h.name in result.qp.wrenches
    }
    causes = []  # every limit that the best distribution sits on: the hands' first, often the one a user set
    if normals and max(normals.values()) >= s.contact.hands.max_normal_force - 1e-6:
        causes.append(f"the hand normal-force limit of {s.contact.hands.max_normal_force:g} N")
    if at_limit:
        causes.append(
            f"the torque limit ({100 * s.wbc.torque_limit_fraction:g} % of the URDF effort) of {', '.join(at_limit)}"
        )
    cause = " and ".join(causes) or "the friction and centre-of-pressure limits of the contacts"
    raise InfeasibleStart(
        f"{s.name}: the initial posture (CoM x = {s.initial.com_x:g} m) cannot be held at rest: it exceeds {cause} "
        f"(CoM wrench short by {np.linalg.norm(error[:3]):.0f} N, {np.linalg.norm(error[3:]):.1f} N m)"
    )


def _posture(
    robot: RobotModel, s: Scenario, scene: WallScene | ChairScene, hand_x: float, perch_at: float | None = None
) -> PostureSolution:
    i = s.initial
    try:
        if isinstance(scene, ChairScene):
            z = scene.armrest_height + robot.spec.hands[0].radius
            y = 0.5 * scene.armrest_spacing
            hands = (np.array([hand_x, y, z]), np.array([hand_x, -y, z]))
            sitting = chair_sit_posture(
                robot,
                seat_height=scene.seat_height,
                seat_tilt=scene.tilt,
                seat_front=scene.seat_front,
                com_x=i.com_x,
                hand_positions=hands,
                forearms_vertical=i.forearms_vertical,
                perch_at=perch_at,
            )
            if perch_at is not None and (slope := seat_slope(robot, sitting.q) - scene.seat_tilt) <= PERCH_SLOPE:
                raise InfeasibleStart(  # the backs of the seat surfaces would dip into the seat behind its edge
                    f"{s.name}: perched on the seat's front edge the seat surfaces slope {slope:.1f} degrees down to "
                    f"the front from the seat's top, not more than {PERCH_SLOPE:g}: they would lie on the seat"
                )
            return sitting
        return wall_lean_posture(
            robot,
            wall_distance=scene.wall_distance,
            hand_height=i.hand_height,
            hand_spacing=i.hand_spacing,
            com_x=i.com_x,
            max_base_tilt=None if i.max_base_tilt is None else math.radians(i.max_base_tilt),
        )
    except PostureError as exc:
        hint = ""
        if isinstance(scene, WallScene) and exc.task in {"com", *(h.name for h in robot.spec.hands)}:
            hint = " (out of the arms' reach: bring the wall nearer with scene.wall_distance, or the CoM toward it)"
        raise InfeasibleStart(f"{s.name}: {exc}{hint}") from None


def held_posture(
    robot: RobotModel, s: Scenario, scene: WallScene | ChairScene
) -> tuple[PostureSolution, tuple[str, ...]]:
    """The initial posture, checked on the chair and held at rest (`check_static_feasibility`); and the notes
    on what it changed. On a chair whose hands cannot be reached or held where the scenario puts them
    (`hand_placements`: ``initial.hand_x``, perched ``initial.perch_hand_ratio``), the hands are tried along the
    armrests (`HAND_SEARCH_STEP` apart, nearest first, up to ``initial.hand_x_search`` away and over the bars);
    when none holds with the thighs flat on the seat, the same again with the thighs perched on its front edge
    (`perch_points`; ``initial.perch``, beyond the paper: its TORO sat flat). The first refusal is raised when
    none holds."""
    i = s.initial
    first: InfeasibleStart | None = None  # of every try: the refusal
    perched: InfeasibleStart | None = None  # of the first perch tried
    perches = (None, *perch_points(robot)) if isinstance(scene, ChairScene) and i.perch else (None,)
    ways = {p: hand_placements(s, scene, perched=p) for p in (False, True)}  # sitting flat / perched: the hands
    for perch_at in perches:
        placements = ways[perch_at is not None]
        target = placements[0]
        here: InfeasibleStart | None = None  # of this way of sitting: why the hands moved
        for hand_x in placements:
            try:
                posture = _posture(robot, s, scene, hand_x, perch_at)
                check_start_is_upright(posture.q, s)  # (another placement or perch may recline the trunk less)
                check_static_feasibility(robot, posture.q, s, scene)  # its WBC's seat contacts refuse thighs off it
            except InfeasibleStart as exc:
                first, here = first or exc, here or exc
                if perch_at is not None:
                    perched = perched or exc
                continue
            notes: tuple[str, ...] = ()
            if perch_at is not None:
                notes += (
                    f"{' and '.join(c.name for c in robot.spec.seat)} perched on the seat's front edge, sloping "
                    f"{seat_slope(robot, posture.q):.0f} degrees: no posture with them flat on the seat reaches or "
                    f"holds the targets ({first})",
                )
            if hand_x != target:
                notes += (
                    f"hands at x = {hand_x:.2f} m on the armrests: no posture reaches or holds them at "
                    f"x = {target:.2f} m ({here})",
                )
            elif isinstance(scene, ChairScene) and target != (wanted := _wanted_hand_x(s, perch_at is not None))[0]:
                notes += (
                    f"hands at x = {target:.2f} m, at the armrests' end: {wanted[1]} = {wanted[0]:.2f} m is beyond it",
                )
            return posture, notes
    assert first is not None
    said = []
    flat, perched_at = ways[False], ways[True]
    if len(flat) > 1:
        said.append(f"the hands were also tried at x = {_xs(flat)} m along the armrests")
    if perched is not None:
        said.append(f"with the thighs perched on the seat's front edge: {str(perched).removeprefix(f'{s.name}: ')}")
        if perched_at != flat:
            said[-1] += f" (the hands perched at x = {_xs(perched_at)} m)"
    raise InfeasibleStart(f"{first} ({'; '.join(said)})") if said else first


def _xs(placements: list[float]) -> str:
    return ", ".join(f"{x:.2f}" for x in placements)


ARMREST_END = 0.02  # m: the hands' contact points stay this far from the armrests' ends


def hand_placements(s: Scenario, scene: WallScene | ChairScene, perched: bool = False) -> list[float]:
    """The hands' placements along x (m, world) to try, in order, the first where they first go: on a wall
    ``initial.hand_x`` alone; on a chair `armrest_hand_x`, then along the armrests `HAND_SEARCH_STEP` apart,
    nearest first, up to ``initial.hand_x_search`` away."""
    if not isinstance(scene, ChairScene):
        return [s.initial.hand_x]
    target = armrest_hand_x(s, scene, perched)
    back, front = _hand_range(scene)
    placements = [target]
    for k in range(1, int(round(s.initial.hand_x_search / HAND_SEARCH_STEP)) + 1):
        placements += [x for x in (target - k * HAND_SEARCH_STEP, target + k * HAND_SEARCH_STEP) if back < x < front]
    return placements


def armrest_hand_x(s: Scenario, chair: ChairScene, perched: bool = False) -> float:
    """Where along x the hands first go on the armrests (m, world): `_wanted_hand_x` within the armrests
    (`ARMREST_END` from their ends)."""
    back, front = _hand_range(chair)
    return min(max(_wanted_hand_x(s, perched)[0], back), front)


def _wanted_hand_x(s: Scenario, perched: bool) -> tuple[float, str]:
    """The hands' x (m, world) that the scenario asks for, and the keys that say it: ``initial.perch_hand_ratio
    * initial.com_x`` perched (when set), else ``initial.hand_x``, from ``initial.com_x`` with
    ``initial.hand_x_from_com``."""
    i = s.initial
    if perched and i.perch_hand_ratio is not None:
        return i.perch_hand_ratio * i.com_x, "initial.perch_hand_ratio * initial.com_x"
    if i.hand_x_from_com:
        return i.com_x + i.hand_x, "initial.com_x + initial.hand_x"
    return i.hand_x, "initial.hand_x"


def _hand_range(chair: ChairScene) -> tuple[float, float]:
    """The x range (m) along the armrests where the hands may go: `ARMREST_END` inside their ends."""
    return chair.armrest_back + ARMREST_END, chair.armrest_front - ARMREST_END


MIN_SEAT_OVERLAP = 0.5  # of a seat surface's length that must lie on the seat
# Along a seat surface (0: its back end, 1: its front end), where a perch puts the seat's edge, in the order
# tried: near the surface's front end first (the pelvis furthest back on the seat, the trunk reclined least,
# the most room to the 45 degrees of base tilt counted as a fall), then mid-thigh, then nearer the hip.
PERCH_POINTS = (0.9, 0.5, 0.25)
PERCH_SLOPE = 2.0  # degrees: a seat surface sloping more than this down from the seat's top rests on its edge
EDGE_CONTACT_LENGTH = 0.004  # m: the CoP range along a thigh perched on the seat's edge (a line contact)


def perch_points(robot: RobotModel) -> tuple[float, ...]:
    """The local x (m) of the seat surface's point that a perched posture puts on the seat's front edge, in the
    order they are tried (`PERCH_POINTS` along the first seat surface)."""
    x0, x1 = robot.spec.seat[0].x_range if robot.spec.seat else (0.0, 0.0)
    return tuple(x0 + f * (x1 - x0) for f in PERCH_POINTS)


def surface_slope(placement: pin.SE3) -> float:
    """How far (degrees) the x axis of a surface frame at ``placement`` points down from the horizontal."""
    return math.degrees(math.asin(-float(placement.rotation[2, 0])))


def seat_slope(robot: RobotModel, q: np.ndarray) -> float:
    """`surface_slope` of the first seat surface in posture ``q``."""
    return surface_slope(robot.frame_placement(q, robot.spec.seat[0].name))


def seat_surfaces_on_the_chair(
    robot: RobotModel, q0: np.ndarray, s: Scenario, chair: ChairScene
) -> tuple[SoleSpec, ...]:
    """The seat surfaces (`RobotSpec.seat`) of the sitting posture ``q0`` cut to the part that lies on the
    chair's seat: on a low seat the knees rise and a thigh reaches beyond the seat's front edge, where it
    rests on the seat behind the edge only, so its contact rectangle (the CoP range of the WBC's seat contact)
    ends at the edge. Refuses a posture with a surface beyond the seat's back edge, along no horizontal line
    through the seat's front, or with less than `MIN_SEAT_OVERLAP` of its length on the seat (the controller
    would lean on air). A surface sloping down toward the front by more than `PERCH_SLOPE` from the seat's
    top (a thigh perched on a seat too high for it to lie flat) touches the seat along its front edge only: its
    rectangle is cut to `EDGE_CONTACT_LENGTH` across the edge, and it is refused when the edge misses it."""
    back, front = chair.seat_back, chair.seat_front
    surfaces = []
    for seat in robot.spec.seat:
        placement = robot.frame_placement(q0, seat.name)
        xs = [float((placement * np.array([x, y, 0.0]))[0]) for x, y in seat.corners]
        along, across = placement.rotation[0, :2]  # d(world x) / d(local x), d(world x) / d(local y)
        (x0, x1), (y0, y1) = seat.x_range, seat.y_range
        reach = placement.translation[0] + max(across * y0, across * y1)  # the world x of local x = 0, worst y
        slope = surface_slope(placement) - chair.seat_tilt
        surfaces.append(seat)
        if slope > PERCH_SLOPE and abs(along) > 0.5:  # perched: on the edge line only
            edge = float((front - reach) / along)
            if not x0 - 1e-6 <= edge <= x1 + 1e-6:  # (a perch puts the edge at a surface's end to rounding)
                raise InfeasibleStart(
                    f"{s.name}: the thigh {seat.name!r} slopes {slope:.0f} degrees down to the knee and the seat's "
                    f"front edge (x = {front:g} m) misses it (x from {min(xs):.3f} to {max(xs):.3f} m)"
                )
            half = 0.5 * EDGE_CONTACT_LENGTH
            edge = min(max(edge, x0 + half), x1 - half)
            surfaces[-1] = replace(seat, x_range=(edge - half, edge + half))
            continue
        if back <= min(xs) and max(xs) <= front:
            continue
        cut = x0, x1
        if back <= min(xs) and abs(along) > 0.5:  # the front edge cuts the surface across its length
            edge = float((front - reach) / along)
            cut = (x0, min(x1, edge)) if along > 0.0 else (max(x0, edge), x1)
        if cut[1] - cut[0] < MIN_SEAT_OVERLAP * (x1 - x0):
            raise InfeasibleStart(
                f"{s.name}: the thigh {seat.name!r} reaches x from {min(xs):.3f} to {max(xs):.3f} m, "
                f"{'beyond' if min(xs) < back else 'less than half of it on'} the seat (x from {back:g} to "
                f"{front:g} m); move scene.seat_front"
            )
        surfaces[-1] = replace(seat, x_range=cut)
    return tuple(surfaces)


MAX_START_PENETRATION = 0.005  # m: a start with a body deeper in the scene is thrown out of it at the first step


def check_start_is_upright(q0: np.ndarray, s: Scenario) -> None:
    """Refuse an initial posture whose base is tilted past the fall criterion (`upright.metrics.MAX_TILT_FALL`):
    a run would judge it fallen at its first tick."""
    tilt = float(tilt_degrees(q0[None])[0])
    if tilt > MAX_TILT_FALL:
        raise InfeasibleStart(
            f"{s.name}: the posture that reaches these targets has its base tilted {tilt:.0f} degrees (a run counts "
            f"more than {MAX_TILT_FALL:g} as a fall); bring the hands higher or the CoM nearer the feet"
        )


def check_start_is_upright_and_clear(sim: Simulator, q0: np.ndarray, s: Scenario) -> None:
    """Refuse an initial posture that a run would judge fallen at its first tick: the base tilted past the
    fall criterion (`upright.metrics.MAX_TILT_FALL`), or a body other than the feet, the hands (and on a
    chair the thighs and pelvis) touching the scene, e.g. the knees against a near wall; or one of those that may
    touch more than `MAX_START_PENETRATION` inside the scene (e.g. a pelvis whose collision box reaches below the
    thighs' seat)."""
    robot = sim.robot
    check_start_is_upright(q0, s)
    allowed = {sim.body_of_contact(c.name) for c in (*robot.spec.soles, *robot.spec.hands)}
    if isinstance(sim.scene, ChairScene):
        allowed |= {sim.body_of_contact(c.name) for c in robot.spec.seat} | {sim.base_body}
    extra = sorted(sim.touching_bodies() - allowed)
    if extra:
        raise InfeasibleStart(
            f"{s.name}: in the posture that reaches these targets {', '.join(extra)} touch the {sim.scene.kind} "
            f"(only the feet and hands may); move the {sim.scene.kind} or the CoM"
        )
    depth, body = sim.deepest_penetration()
    if depth > MAX_START_PENETRATION:
        raise InfeasibleStart(
            f"{s.name}: in the posture that reaches these targets {body} starts {1000 * depth:.0f} mm inside the "
            f"{sim.scene.kind} (its collision shape; the contacts of the posture are the spec's seat, soles and hands)"
        )


def scene_of(s: Scenario) -> WallScene | ChairScene:
    """The simulated environment of a scenario (`ScenarioError` for a floor, where nothing is to stand up
    from). On a chair the hands must land on the armrests."""
    scene = s.scene
    if isinstance(scene, ChairScene):
        back, front = scene.armrest_back, scene.armrest_front
        if not scene.armrests:
            raise ScenarioError(f"{s.name}: scene.armrests is false: the hands go on the chair's armrests")
        if not s.initial.hand_x_from_com and not back < s.initial.hand_x < front:
            raise ScenarioError(
                f"{s.name}: initial.hand_x = {s.initial.hand_x:g} m is not over the armrests "
                f"(x from {back:g} to {front:g} m)"
            )
        return scene
    if isinstance(scene, WallScene):
        return scene
    raise ScenarioError(
        f"{s.name}: scene.kind {scene.kind!r} has no standing-up run (the robot needs a wall or a chair)"
    )


def _push_body(robot: RobotModel, which: str) -> str:
    """The link ``disturbance.push_body`` names: the spec's torso link, or the base (the URDF's root link)."""
    if which == "torso":
        return robot.spec.torso_link
    return robot.base_link


def _check_standing_point(robot: RobotModel, s: Scenario) -> None:
    """`StandUpConfig.standing_com_x` must lie over the soles (x about the sole frames' midpoint, the world's
    origin): a standing point beyond them is a fall asked for."""
    x = s.strategy.standing_com_x
    lo = max(sole.x_range[0] for sole in robot.spec.soles)
    hi = min(sole.x_range[1] for sole in robot.spec.soles)
    if not lo < x < hi:
        raise ScenarioError(
            f"{s.name}: strategy.standing_com_x {x:g} m is not over {robot.spec.name}'s soles "
            f"(x from {lo:g} to {hi:g} m about the sole frames' midpoint)"
        )


def build(s: Scenario) -> Built:
    scene = scene_of(s)
    robot = RobotModel(get_robot_spec(s.robot.name), with_geometry=True, with_seat=isinstance(scene, ChairScene))
    _check_standing_point(robot, s)
    posture, notes = held_posture(robot, s, scene)
    d = s.disturbance
    pushes = (
        (Push(force=d.force, start=d.push_time, duration=d.push_duration, body=_push_body(robot, d.push_body)),)
        if d.push_duration > 0
        else ()
    )
    physics = PhysicsConfig(
        mass_scale=s.robot.sim_mass_scale,
        link_mass_spread=s.robot.sim_link_mass_spread,
        link_com_spread=s.robot.sim_link_com_spread,
        perturbation_seed=s.run.seed,
    )
    sim = Simulator(robot, scene, physics=physics, sensors=s.sensors, pushes=pushes, seed=s.run.seed)
    sim.reset(posture.q)
    check_start_is_upright_and_clear(sim, posture.q, s)
    return Built(s, robot, posture.q, sim, _controller(robot, posture.q, s, scene), notes)
