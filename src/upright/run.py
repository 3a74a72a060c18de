"""One closed-loop run: measure, control, step, record, until the run's duration.

The loop is the same for every controller: anything with ``command(terms, t) -> object with .tau`` runs in it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from upright import interrupts
from upright.errors import SimulationError
from upright.model import ModelTerms, RobotModel
from upright.sim.simulator import Simulator


class _Command(Protocol):
    @property
    def tau(self) -> np.ndarray: ...


class Controller(Protocol):
    def command(self, terms: ModelTerms, t: float) -> _Command: ...


@dataclass(frozen=True)
class RunLog:
    """One row per control tick.

    Attributes:
        t: time (s) at the start of the tick.
        q, v: the simulator's true state (Pinocchio convention): what every verdict is judged on.
        q_measured, v_measured: the state the controller was fed (noise and delay of the sensors applied).
        tau: joint torques sent (N m).
        com: CoM of the true state (m, world).
        contact_bodies: per tick, the robot bodies touching the environment, sorted, joined by ``,``.
        wall_time: seconds of wall clock the loop took (controller + physics + video).
        error: why the simulation stopped early (it diverged), None when it ran its whole duration; the arrays
            then hold the ticks before it.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_measured: np.ndarray
    v_measured: np.ndarray
    tau: np.ndarray
    com: np.ndarray
    contact_bodies: tuple[str, ...]
    wall_time: float
    error: str | None = None

    @property
    def touched(self) -> set[str]:
        """Every robot body that touched the environment at some tick (``contact_bodies`` decoded)."""
        return {body for row in self.contact_bodies for body in row.split(",") if body}

    def save(self, path: Path) -> None:
        np.savez_compressed(
            path,
            t=self.t,
            q=self.q,
            v=self.v,
            q_measured=self.q_measured,
            v_measured=self.v_measured,
            tau=self.tau,
            com=self.com,
            contact_bodies=np.array(self.contact_bodies),
        )


def simulate(
    sim: Simulator,
    robot: RobotModel,
    controller: Controller,
    duration: float,
    *,
    on_tick: Callable[[], None] | None = None,
) -> RunLog:
    """Run ``controller`` on ``sim`` from its current state for ``duration`` seconds."""
    n = int(round(duration / sim.control_dt))
    t = np.empty(n)
    q = np.empty((n, robot.nq))
    v = np.empty((n, robot.nv))
    q_meas = np.empty((n, robot.nq))
    v_meas = np.empty((n, robot.nv))
    tau = np.empty((n, robot.n_joints))
    com = np.empty((n, 3))
    bodies: list[str] = []
    start = time.perf_counter()
    true_state = sim.state
    error = None
    done = n
    with interrupts.held() as interrupt:  # a Ctrl-C ends the run between ticks, never inside a kernel
        for k in range(n):
            interrupt.deliver()
            measured = sim.measure()
            terms = robot.update(measured.q, measured.v)
            cmd = controller.command(terms, measured.t)
            t[k], q[k], v[k], tau[k] = sim.t, true_state.q, true_state.v, cmd.tau
            q_meas[k], v_meas[k] = measured.q, measured.v
            com[k] = robot.com(true_state.q)
            bodies.append(",".join(sorted(sim.touching_bodies())))
            if on_tick is not None:
                on_tick()
            try:
                true_state = sim.step(cmd.tau)
            except SimulationError as exc:  # the physics broke down: keep what came before, say why
                error, done = str(exc), k + 1
                break
    return RunLog(
        t=t[:done],
        q=q[:done],
        v=v[:done],
        q_measured=q_meas[:done],
        v_measured=v_meas[:done],
        tau=tau[:done],
        com=com[:done],
        contact_bodies=tuple(bodies),
        wall_time=time.perf_counter() - start,
        error=error,
    )
