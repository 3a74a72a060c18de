"""Plots in the manner of the paper's figures, from a run's log alone.

Each file is ``fig<label>_<plot>.png``, the label being the paper's figure that the plot reproduces (given by
the scenario's ``[figures]``: the wall simulation's Figs. 6-9, the chair's 11a-b, the hardware experiment's
13-15); ``<plot>.png`` when the label is empty.

- ``com_wrench``: the CoM wrench along x, commanded (w_c^cmd) and realized by the QP (w_c), whole run and the
  push (the first 0.5 s, or up to 0.1 s after a later switch; paper Fig. 6).
- ``tracking``: CoM, DCM and VRP on x and z, measured and commanded, with the feet's support interval on x
  (paper Fig. 7).
- ``cam``: l_c^ref and the CAM the optimizer induces, and tau_y^ref (paper Fig. 8).
- ``waist_arm``: waist pitch and the right arm's joints, commanded and measured (paper Fig. 9).
- ``balance.png``, only when the standing balance (``strategy.cmp_limit``) changed the CoM wrench: around the
  ticks where it did, the DCM (the true one, and the one the limit protects) and the CoPs along x (the one the
  commanded wrench needs, the limited one on the usable edge), the CoM force along x (commanded, given to the
  QP, delivered) and the base pitch. No paper figure: beyond the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from upright.metrics import Metrics  # noqa: E402
from upright.model import RobotModel  # noqa: E402


def _events(ax: Any, metrics: Metrics, until: float = math.inf, since: float = -math.inf) -> None:
    """Vertical lines at the events from ``since`` to ``until`` (s), their labels staggered so that close events
    stay readable."""
    ev = metrics.events
    for row, name, when, style in (  # the label rows: detach, switch and settled can be close, push is early
        (0, "push", ev.push_start, ":"),
        (1, "detach L", ev.hand_detach_left, "-."),
        (2, "switch", ev.switch, "--"),
        (0, "settled", ev.settled, ":"),
    ):
        if when is not None and since <= when <= until:
            ax.axvline(when, color="0.4", ls=style, lw=0.8)
            y = 1.0 - 0.06 * row
            ax.text(when, y, f" {name}", transform=ax.get_xaxis_transform(), fontsize=7, va="top", color="0.3")


def _file(out: Path, plot: str, labels: Mapping[str, str]) -> Path:
    label = labels.get(plot, "")
    return out / (f"fig{label}_{plot}.png" if label else f"{plot}.png")


def _cf(plot: str, labels: Mapping[str, str]) -> str:
    label = labels.get(plot, "")
    return f" (cf. paper Fig. {label})" if label else ""


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _pitch(rotations: np.ndarray) -> np.ndarray:
    return np.array([pin.rpy.matrixToRpy(r)[1] for r in rotations])


def write_plots(
    log: dict[str, np.ndarray],
    metrics: Metrics,
    robot: RobotModel,
    out: Path,
    labels: Mapping[str, str],
) -> list[Path]:
    """Write the four plots of the module docstring into ``out`` for the robot that ran; ``labels`` maps each
    plot to its paper figure (a scenario's ``[figures]``, `upright.scenarios.config.FiguresSection`)."""
    t = log["t"]
    written = []

    # The right panel zooms on the push (the paper's Fig. 6b): the first 0.5 s, longer if the switch is later.
    zoom = max(0.5, (metrics.events.switch or 0.0) + 0.1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for ax, until in zip(axes, (math.inf, zoom), strict=True):
        mask = t <= until
        # The commanded force drawn wide beneath the QP's: where the QP delivers it, both stay visible.
        ax.plot(t[mask], log["com_wrench_cmd"][mask, 0], color="tab:blue", lw=3.0, label=r"$w_c^{cmd,x}$ (commanded)")
        ax.plot(t[mask], log["com_wrench"][mask, 0], color="tab:red", lw=1.2, label=r"$w_c^x$ (QP)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("CoM force x (N)")
        ax.grid(alpha=0.3)
        _events(ax, metrics, until)
    axes[0].legend(fontsize=8)
    axes[0].set_title("CoM wrench along x" + _cf("com_wrench", labels))
    axes[1].set_title(f"first {zoom:.2f} s")
    axes[1].set_xlim(0.0, zoom)
    written.append(_save(fig, _file(out, "com_wrench", labels)))

    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for ax, axis, label in ((axes[0], 0, "x"), (axes[1], 2, "z")):
        ax.plot(t, log["com"][:, axis], color="tab:blue", label="CoM")
        ax.plot(t, log["com_ref"][:, axis], color="tab:blue", ls="--", lw=1)
        ax.plot(t, log["dcm"][:, axis], color="tab:green", label="DCM")
        ax.plot(t, log["dcm_ref"][:, axis], color="tab:green", ls="--", lw=1)
        ax.plot(t, log["vrp"][:, axis], color="tab:red", label="VRP", lw=0.9)
        ax.plot(t, log["vrp_ref"][:, axis], color="tab:red", ls="--", lw=1)
        ax.set_ylabel(f"{label} (m)")
        ax.grid(alpha=0.3)
        _events(ax, metrics)
    x_cor = robot.spec.soles[0].x_cor
    axes[0].axhspan(-x_cor, x_cor, color="gold", alpha=0.15, label="feet (±x_cor)")
    axes[0].plot(t, log["dcm_cutoff_x"], color="0.5", lw=0.8, label=r"$\xi_{cutoff}^x$")
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title("CoM, DCM and VRP: solid measured, dashed commanded" + _cf("tracking", labels))
    axes[1].set_xlabel("t (s)")
    written.append(_save(fig, _file(out, "tracking", labels)))

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    axes[0].plot(t, log["cam_ref"][:, 1], color="tab:red", label=r"$l_{c,y}^{ref}$", lw=2.0)
    axes[0].plot(t, log["cam_optimized"][:, 1], color="tab:blue", ls="--", label="induced by the optimizer")
    axes[0].plot(t, log["cam"][:, 1], color="0.4", lw=0.8, label="measured")
    axes[0].set_ylabel(r"$l_{c,y}$ (kg m²/s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Centroidal angular momentum" + _cf("cam", labels))
    axes[1].plot(t, log["tau_y_ref"], color="tab:purple")
    axes[1].set_ylabel(r"$\tau_y^{ref}$ (N m)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        _events(ax, metrics)
    written.append(_save(fig, _file(out, "cam", labels)))

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    measured_pitch = np.array(
        [pin.rpy.matrixToRpy(pin.Quaternion(r[6], r[3], r[4], r[5]).matrix())[1] for r in log["q"]]
    )
    axes[0, 0].plot(t, np.degrees(_pitch(log["base_rotation_cmd"])), color="tab:red", label="commanded (CAM)")
    axes[0, 0].plot(t, np.degrees(measured_pitch), color="tab:blue", label="measured")
    axes[0, 0].set_ylabel("waist pitch (deg)")
    axes[0, 0].legend(fontsize=8)
    for ax, i in zip(axes.flat[1:], _right_arm_joints(robot), strict=True):
        joint = robot.joint_names[i]
        commanded = np.degrees(log["joint_cmd"][:, i])
        # While the hand is a contact (pushing, or in its release ramp) the arm is a contact chain and the WBC
        # uses no joint command for it: shown from the first tick after the detachment without hand wrench.
        detach = metrics.events.hand_detach_right
        hand = log.get("contact_wrench_right_hand")
        free = t >= (detach if detach is not None else np.inf)
        if hand is not None:
            free &= np.cumsum(free & ~np.any(hand != 0.0, axis=1)) > 0
        commanded = np.where(free, commanded, np.nan)
        ax.plot(t, commanded, color="tab:red", label="commanded (once the hand is off)")
        ax.plot(t, np.degrees(log["q"][:, 7 + i]), color="tab:blue", label="measured")
        ax.set_ylabel(f"{joint} (deg)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        _events(ax, metrics)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle("Waist and right-arm motion" + _cf("waist_arm", labels))
    written.append(_save(fig, _file(out, "waist_arm", labels)))
    balance = _balance_plot(log, metrics, out)
    return written + ([balance] if balance is not None else [])


def _right_arm_joints(robot: RobotModel) -> tuple[int, int, int]:
    """The joints the paper's Fig. 9 shows of the right arm (the spec's second hand): the first two from the
    shoulder and the elbow."""
    chain = robot.limb_joints(robot.spec.hands[1].name)
    return int(chain[0]), int(chain[1]), robot.joint_index(robot.spec.elbows[1])


def _balance_plot(log: dict[str, np.ndarray], metrics: Metrics, out: Path) -> Path | None:
    """``balance.png`` of the module docstring, or None when the limit never acted."""
    t = log["t"]
    acted = np.any(log["com_wrench_limited"] != log["com_wrench_cmd"], axis=1)
    if not acted.any():
        return None
    first, last = t[np.argmax(acted)], t[len(acted) - 1 - np.argmax(acted[::-1])]
    mask = (t >= first - 0.3) & (t <= last + 0.5)
    pitch = np.degrees([pin.rpy.matrixToRpy(pin.Quaternion(r[6], r[3], r[4], r[5]).matrix())[1] for r in log["q"]])
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t[mask], log["dcm"][mask, 0], color="tab:green", label="DCM")
    if "dcm_momentum" in log:  # NaN where the limit was off
        axes[0].plot(
            t[mask],
            log["dcm_momentum"][mask, 0],
            color="tab:green",
            ls=":",
            label="the limit's DCM (with strategy.cmp_momentum: the angular momentum given back)",
        )
    axes[0].plot(t[mask], log["cop_needed"][mask, 0], color="tab:blue", lw=0.9, label="CoP the commanded wrench needs")
    axes[0].plot(t[mask], log["cop_limited"][mask, 0], color="tab:red", label="CoP of the limited wrench")
    axes[0].set_ylabel("x (m)")
    axes[0].set_ylim(-0.3, 0.3)
    axes[1].plot(t[mask], log["com_wrench_cmd"][mask, 0], color="tab:blue", label=r"$w_c^{cmd,x}$ (commanded)")
    axes[1].plot(t[mask], log["com_wrench_limited"][mask, 0], color="tab:orange", label="limited (to the QP)")
    axes[1].plot(t[mask], log["com_wrench"][mask, 0], color="tab:red", ls="--", label=r"$w_c^x$ (QP)")
    axes[1].set_ylabel("CoM force x (N)")
    axes[2].plot(t[mask], pitch[mask], color="tab:blue")
    axes[2].set_ylabel("base pitch (deg)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        _events(ax, metrics, until=float(t[mask][-1]), since=float(t[mask][0]))
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    axes[2].set_xlim(t[mask][0], t[mask][-1])
    axes[0].set_title("Standing balance: the CoM wrench limited to what the feet can do")
    return _save(fig, out / "balance.png")
