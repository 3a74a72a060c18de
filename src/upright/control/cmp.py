"""The CoM wrench kept within what the feet can do: the CoP saturated at the support polygon, the desired moment
kept and the force cut, unless the DCM needs the force; then the moment gives way (angular momentum, the hip
strategy), by a bounded CMP-CoP offset. Beyond the paper.

A desired CoM wrench ``(f, tau)`` (world, moment about the CoM ``c``) on feet whose soles lie in the plane
``z = p_z`` puts the centre of pressure at (h = c_z - p_z)

    p_x = r_x - tau_y / f_z,   p_y = r_y + tau_x / f_z,   with the CMP  r = c_xy - h f_xy / f_z

(the point where the force line through the CoM meets the ground). When p lies outside the feet's usable CoP
range, no contact wrench realizes the desired one; the wrench QP (6) then finds the least-squares compromise
of its weights, and with the moment weighted above the force (as the paper does) that compromise gives up the
force: a robot pushed beyond the usable edge gets almost none of the restoring force its CoM impedance asks
for, and its DCM walks out over the toes (measured on Talos standing after the wall run, shoved forward by 18 N s).

`limit_com_wrench` makes the priorities explicit instead. Per horizontal axis, with the moment written as
``mu = (tau_y, -tau_x)`` so that ``p = r - mu / f_z`` on both axes, and the CoP ``p_d`` of the desired wrench
beyond the usable range:

1. the CoP goes to the nearest edge ``p_e`` (the whole usable range is used);
2. the desired moment is kept, and the force reduced to the CMP ``r_keep = p_e + mu_d / f_z``, *unless* that
   CMP lets the DCM ``xi`` diverge. The CMP must lie at least at ``r_need`` outward: the CMP that makes the
   DCM converge, ``xi + kappa (xi - xi_ref)`` (``xi' = -omega kappa (xi - xi_ref)``, II-D), but no further
   than the edge while the DCM is inside it; with the DCM beyond the edge, ``xi + kappa (xi - p_e)``, which
   brings it back to the edge (``xi' = -omega kappa (xi - p_e)``; the CAM reference (20) asks for the
   angular momentum ``f_z (xi - p_e)``, this for ``(1 + kappa)`` times it). Then the CMP goes to ``r_need``
   (no further than the desired CMP), and the moment takes the difference, an angular-momentum rate of
   ``f_z (r - r_keep)`` (the hip strategy: the trunk gives way);
3. that deviation of the moment is bounded by ``max_offset f_z``, so that the trunk's excursion stays bounded.

So the paper's priority (the moment above the force) holds wherever the DCM can still be brought back by the
CoP, and the force wins only as far as the DCM needs it. ``omega = sqrt(g / h)``.

**With the angular momentum** (``CmpLimitConfig.momentum``). The rule above looks at the DCM alone, but the
moment it lets the trunk take is angular momentum the robot must give back later with a moment of the other
sign, which puts the CMP behind the CoP and drives the DCM out again. (Talos standing, shoved 30 N s forward
at the pelvis: the DCM reached the edge; there the CMP stayed on the CoP with no moment, the trunk kept the
angular momentum it had taken and pitched on, and once its spring asked more than ``max_offset`` the DCM
walked out over the toes.) Per axis, with ``l`` the angular momentum about the CoM in CMP units
(``L_y / f_z`` along x, ``-L_x / f_z`` along y, so that ``l' = r - p``):

- the *DCM with the angular momentum given back* is ``eta = xi + beta l``, ``beta = omega / (1 + omega T)``:
  giving ``l`` back with a moment that decays over ``T`` (``momentum_time``), ``r - p = -(l / T) exp(-s / T)``,
  shifts the DCM of ``xi' = omega (xi - r)`` by ``beta l``;
- the CMP must make it converge, ``eta' = -omega kappa (eta - t)``, hence (``eta' = omega xi - beta p -
  (omega - beta) r``) ``r_need = (omega xi - beta p + omega kappa (eta - t)) / (omega - beta)``, which is
  ``xi + kappa (xi - t)`` when ``l = 0``; the target ``t`` is the reference DCM, but no further inside than
  ``dcm_margin`` from the edge. So with the DCM beyond the edge the trunk takes a moment early and hard (a
  capture with a flywheel), and with it inside, the trunk's spring may give the momentum back as far as
  ``eta`` keeps converging;
- ``max_offset`` bounds the moment itself, ``|r - p| <= max_offset`` (what the hips can give), not its
  deviation from the desired one: a trunk spring that asks a large moment back no longer takes the DCM out.

`upright.capture` computes what this competes with: the least trunk excursion with which a linear inverted
pendulum with a flywheel recovers a shove at all.

The result has its CoP inside the range, so the QP reproduces it (the friction and torque rows permitting).
The range is the axis-aligned box of the soles' corners, each sole shrunk by its CoP margin: the support
polygon of two feet side by side (it over-approximates the polygon's corners when one foot is ahead of the
other; the QP's per-foot CoP rows still hold).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from upright.errors import UprightError
from upright.jit import kernel
from upright.physics import GRAVITY
from upright.robots.spec import SoleSpec


class CmpLimitError(UprightError):
    """Impossible limits for the CoM wrench."""


@dataclass(frozen=True)
class CmpLimitConfig:
    """Attributes:
    max_offset: largest deviation of the moment from the desired one, as a CMP-CoP offset (m) per axis; with
        ``momentum``, the largest CMP-CoP offset itself.
    dcm_gain: kappa, the DCM convergence the force must keep: xi' = -omega kappa (xi - xi_ref).
    min_normal_force: below this total normal force (N) the wrench is left as it is (no CoP is defined).
    momentum: the rule with the angular momentum of the module docstring (False: the DCM alone).
    momentum_time: T (s), over which the angular momentum is taken to be given back (with ``momentum``).
    dcm_margin: how far inside the usable edge (m) the DCM's target lies at most (with ``momentum``).
    """

    max_offset: float = 0.2
    dcm_gain: float = 1.0
    min_normal_force: float = 50.0
    momentum: bool = False
    momentum_time: float = 0.3
    dcm_margin: float = 0.04

    def __post_init__(self) -> None:
        if self.max_offset < 0.0 or self.dcm_gain < 0.0 or self.min_normal_force <= 0.0:
            raise CmpLimitError("max_offset and dcm_gain must be >= 0, min_normal_force > 0")
        if self.momentum_time <= 0.0 or self.dcm_margin < 0.0:
            raise CmpLimitError("momentum_time must be > 0 and dcm_margin >= 0")


@dataclass(frozen=True)
class CmpLimit:
    """What `limit_com_wrench` did at one tick (world frame, m).

    Attributes:
        wrench: the limited CoM wrench (N, N m about the CoM).
        cop_needed: the CoP (x, y) the desired wrench needs.
        cop: the CoP of the limited wrench, inside the usable range.
        cmp_offset: the moment's deviation as a CMP shift (m, per axis): ``(r - r_keep)``, 0 where the
            desired moment was kept.
        dcm: the DCM (x, y) the limit saw.
        momentum_dcm: ``eta``, the DCM with the angular momentum given back (x, y); the DCM itself without
            ``CmpLimitConfig.momentum``.
    """

    wrench: np.ndarray
    cop_needed: np.ndarray
    cop: np.ndarray
    cmp_offset: np.ndarray
    dcm: np.ndarray
    momentum_dcm: np.ndarray

    @property
    def active(self) -> bool:
        return bool(np.any(self.cop_needed != self.cop))


def usable_corners(sole: SoleSpec, margin: float, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The four corners (4 x 3, world, m) of a sole rectangle shrunk by ``margin``, its frame at ``position``
    with ``rotation``."""
    return _placed(_local_corners(sole.x_range, sole.y_range, margin), position, rotation)


@kernel
def _placed(local: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Points (k x 3) of a frame at ``position`` with ``rotation``, in the world."""
    out = np.empty_like(local)
    for k in range(local.shape[0]):
        for i in range(3):
            out[k, i] = position[i] + (
                rotation[i, 0] * local[k, 0] + rotation[i, 1] * local[k, 1] + rotation[i, 2] * local[k, 2]
            )
    return out


@functools.lru_cache(maxsize=64)
def _local_corners(x_range: tuple[float, float], y_range: tuple[float, float], margin: float) -> np.ndarray:
    """The corners of the shrunk rectangle in the sole frame (4 x 3), read-only (cached)."""
    (x0, x1), (y0, y1) = x_range, y_range
    xs, ys = (x0 + margin, x1 - margin), (y0 + margin, y1 - margin)
    corners = np.array([[x, y, 0.0] for x in xs for y in ys])
    corners.flags.writeable = False
    return corners


def support_range(corners: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], float]:
    """((x_lo, x_hi), (y_lo, y_hi), ground z): the axis-aligned box of the usable soles' corners (k x 3,
    world, each sole's already moved inward by its CoP margin) and their mean height."""
    x0, x1, y0, y1, z = _box(np.ascontiguousarray(corners, dtype=float))
    return (x0, x1), (y0, y1), z


@kernel
def _box(corners: np.ndarray) -> tuple[float, float, float, float, float]:
    """x_min, x_max, y_min, y_max and the mean z of points (k x 3)."""
    x0, x1, y0, y1, z = corners[0, 0], corners[0, 0], corners[0, 1], corners[0, 1], 0.0
    for k in range(corners.shape[0]):
        x0, x1 = min(x0, corners[k, 0]), max(x1, corners[k, 0])
        y0, y1 = min(y0, corners[k, 1]), max(y1, corners[k, 1])
        z += corners[k, 2]
    return x0, x1, y0, y1, z / corners.shape[0]


def limit_com_wrench(
    wrench: np.ndarray,
    com: np.ndarray,
    com_velocity: np.ndarray,
    dcm_ref: np.ndarray,
    ranges: tuple[tuple[float, float], tuple[float, float]],
    ground_z: float,
    config: CmpLimitConfig,
    angular_momentum: np.ndarray | None = None,
) -> CmpLimit:
    """The wrench of the module docstring, from a desired CoM wrench ``(f, tau)`` (6, world), the CoM and its
    velocity (world), the reference DCM ``xi_ref`` (x, y) and, for ``config.momentum``, the angular momentum
    about the CoM (3, world, kg m^2/s; None: zero). In scalar arithmetic: two axes of a few numbers."""
    fx, fy, fz, tx, ty, _ = wrench.tolist()
    cx, cy, cz = com.tolist()
    h = cz - ground_z
    omega = math.sqrt(GRAVITY / h) if h > 0.0 else 0.0
    if omega > 0.0:
        vx, vy = com_velocity[:2].tolist()
        xi = (cx + vx / omega, cy + vy / omega)
    else:
        xi = (cx, cy)
    if fz < config.min_normal_force or h <= 0.0:
        nan = np.full(2, np.nan)
        return CmpLimit(wrench.copy(), nan, nan, np.zeros(2), np.array(xi), np.array(xi))
    beta, ell = 0.0, (0.0, 0.0)
    if config.momentum:
        beta = omega / (1.0 + omega * config.momentum_time)
        if angular_momentum is not None:
            ell = (float(angular_momentum[1]) / fz, -float(angular_momentum[0]) / fz)
    eta = (xi[0] + beta * ell[0], xi[1] + beta * ell[1])
    mu = (ty, -tx)
    r_d = (cx - h * fx / fz, cy - h * fy / fz)
    needed = (r_d[0] - mu[0] / fz, r_d[1] - mu[1] / fz)
    (x0, x1), (y0, y1) = ranges
    if x0 <= needed[0] <= x1 and y0 <= needed[1] <= y1:
        return CmpLimit(wrench.copy(), np.array(needed), np.array(needed), np.zeros(2), np.array(xi), np.array(eta))
    cop, r, offset = list(needed), list(r_d), [0.0, 0.0]
    ref = dcm_ref.tolist()
    k = config.dcm_gain
    for a, (lo, hi) in enumerate(ranges):
        if lo <= needed[a] <= hi:
            continue
        cop[a] = min(max(needed[a], lo), hi)
        side = 1.0 if needed[a] > hi else -1.0  # outward
        r_keep = cop[a] + mu[a] / fz
        u_xi, u_edge, u_ref = side * xi[a], side * cop[a], side * ref[a]  # outward coordinates u = side * x
        if config.momentum:
            u_target = max(u_ref, u_edge - config.dcm_margin)
            u_need = (omega * u_xi - beta * u_edge + omega * k * (side * eta[a] - u_target)) / (omega - beta)
        else:
            # The CMP must reach the DCM's convergence target, or the edge when that lies beyond it; with the
            # DCM beyond the edge, the CMP that brings it back to the edge at the same rate (the angular
            # momentum of (20), with the gain (1 + kappa) instead of 1).
            u_need = min(u_xi + k * (u_xi - u_ref), max(u_edge, u_xi + k * (u_xi - u_edge)))
        r_a = side * max(side * r_keep, min(u_need, side * r_d[a]))
        if config.momentum:
            r_a = min(max(r_a, cop[a] - config.max_offset), cop[a] + config.max_offset)
            offset[a] = r_a - r_keep
        else:
            offset[a] = min(max(r_a - r_keep, -config.max_offset), config.max_offset)
        r[a] = r_keep + offset[a]
    out = wrench.copy()
    out[0], out[1] = (cx - r[0]) * fz / h, (cy - r[1]) * fz / h
    out[4], out[3] = (r[0] - cop[0]) * fz, -((r[1] - cop[1]) * fz)
    return CmpLimit(out, np.array(needed), np.array(cop), np.array(offset), np.array(xi), np.array(eta))
