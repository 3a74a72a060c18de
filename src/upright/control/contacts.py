"""Contacts as the wrench QP sees them: linear inequality rows ``A w <= b`` on one contact's wrench.

Wrenches are those the environment applies **to the robot**, world-aligned, at the contact point: a surface
contact (foot) has ``w = (f, m)`` in R^6 with the moment about the sole frame origin, a point contact (hand)
has ``w = f`` in R^3.

`SurfaceContact` (Caron et al. 2015's conditions, with the linearized inner friction pyramid):

- normal force ``f_n >= f_min`` (unilateral with a minimum) and ``f_n <= f_max`` (used to release);
- friction ``|f_t1|, |f_t2| <= mu / sqrt(2) f_n`` (the pyramid inscribed in the cone);
- centre of pressure inside the sole rectangle: ``x_min f_n <= -m_t2 <= x_max f_n``, ``y_min f_n <= m_t1 <=
  y_max f_n`` (sole-frame components);
- torsion ``|m_n| <= mu_t f_n``.

`PointContact`: ``f_min <= f_n <= f_max`` along the surface normal and the inscribed friction pyramid.

Each contact can be released smoothly (`Contact.release`): its maximum normal force ramps from the normal force
it carried to zero over the release time, its minimum to zero at once; `is_released` then tells the WBC to
drop it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from upright.errors import UprightError
from upright.jit import kernel
from upright.robots.spec import SoleSpec


class ContactError(UprightError):
    """A contact was configured with impossible limits."""


@dataclass(frozen=True)
class ContactConfig:
    """What the controller allows of a contact's normal force. A contact's friction is the surface's (the
    scene's coefficient, the same in the simulator), given to its constructor.

    Attributes:
        min_normal_force: smallest normal force (N) while the contact is held.
        max_normal_force: largest normal force (N); the paper uses 1000 N for hands in simulation, 50 N on
            hardware.
    """

    min_normal_force: float = 10.0
    max_normal_force: float = 1e4

    def __post_init__(self) -> None:
        if not (0.0 <= self.min_normal_force <= self.max_normal_force):
            raise ContactError(
                f"contact normal force limits must satisfy 0 <= min ({self.min_normal_force:g} N) "
                f"<= max ({self.max_normal_force:g} N)"
            )


@dataclass(frozen=True)
class SurfaceContactConfig(ContactConfig):
    """A surface contact's limits: the normal force's, and

    Attributes:
        torsion_coefficient: mu_t (m), the largest |torsional moment| per newton of normal force.
        cop_margin: the centre of pressure is kept this far (m) inside the sole's edges. With the CoP planned on
            the very edge, any tracking error tips the foot onto it.
    """

    torsion_coefficient: float = 0.02
    cop_margin: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.torsion_coefficient < 0.0 or self.cop_margin < 0.0:
            raise ContactError("contact torsion_coefficient and cop_margin must be >= 0")


@dataclass(frozen=True)
class ContactsConfig:
    """The limits of each kind of contact (the scenario's ``[contact]``): the feet's soles, the hands, the
    seat surfaces. The defaults are Talos's: the feet's CoP 3 cm inside the soles (with 0 Talos rocks onto its
    toes, tilting its feet by 40 degrees, while it pushes itself off the wall), the hands between 5 N and the
    paper's 1000 N."""

    feet: SurfaceContactConfig = field(default_factory=lambda: SurfaceContactConfig(cop_margin=0.03))
    hands: ContactConfig = field(default_factory=lambda: ContactConfig(min_normal_force=5.0, max_normal_force=1000.0))
    seat: SurfaceContactConfig = field(default_factory=SurfaceContactConfig)


def _tangents(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``normal`` to a right-handed frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


class Contact:
    """Common state of a contact: its limits and its release ramp."""

    size: int = 0  # wrench dimension
    turns_with_frame: bool = True  # False: `constraint_matrix` ignores the frame's rotation (fixed world rows)

    def __init__(self, name: str, friction: float, config: ContactConfig) -> None:
        """``friction``: Coulomb's coefficient mu of the surface (the pyramid uses mu / sqrt(2))."""
        if not friction > 0.0:
            raise ContactError(f"contact {name!r}: friction must be positive, got {friction}")
        self.name = name
        self.friction = friction
        self.config = config
        self._release_start: float | None = None
        self._release_time = 0.0
        self._release_from = 0.0

    def release(self, t: float, duration: float, current_normal_force: float) -> None:
        """Start releasing at time ``t`` (s): the maximum normal force falls linearly from
        ``current_normal_force`` (N) to zero over ``duration`` (s)."""
        if duration < 0.0:
            raise ContactError("release duration must be >= 0")
        self._release_start = t
        self._release_time = duration
        self._release_from = max(0.0, min(current_normal_force, self.config.max_normal_force))

    @property
    def releasing(self) -> bool:
        return self._release_start is not None

    def normal_force_bounds(self, t: float) -> tuple[float, float]:
        """(min, max) normal force (N) at time ``t``."""
        c = self.config
        if self._release_start is None:
            return c.min_normal_force, c.max_normal_force
        if self._release_time <= 0.0:
            return 0.0, 0.0
        left = 1.0 - (t - self._release_start) / self._release_time
        return 0.0, self._release_from * min(1.0, max(0.0, left))

    def is_released(self, t: float) -> bool:
        """True once a release has run its course."""
        return self._release_start is not None and t >= self._release_start + self._release_time - 1e-12

    def rows(self, rotation: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with ``A w <= b`` for this contact's world-aligned wrench ``w``: `constraint_matrix`, and
        ``b`` zero but for its first two rows, ``-f_n >= -f_min`` and ``f_n <= f_max`` (`normal_force_bounds`)."""
        a = self.constraint_matrix(rotation)
        lo, hi = self.normal_force_bounds(t)
        b = np.zeros(a.shape[0])
        b[0], b[1] = -lo, hi
        return a, b

    def constraint_matrix(self, rotation: np.ndarray) -> np.ndarray:
        """``A`` of `rows`, for the contact frame's orientation ``rotation`` in the world."""
        raise NotImplementedError

    def write_constraint_matrix(self, rotation: np.ndarray, out: np.ndarray, row: int, column: int) -> None:
        """`constraint_matrix` written into ``out`` from ``(row, column)`` on (a QP's matrix, in place)."""
        a = self.constraint_matrix(rotation)
        out[row : row + a.shape[0], column : column + a.shape[1]] = a

    def normal_force(self, wrench: np.ndarray, rotation: np.ndarray) -> float:
        """The normal force (N) of a world-aligned wrench of this contact, whose frame has ``rotation``."""
        raise NotImplementedError


class SurfaceContact(Contact):
    """A foot: 6D wrench at the sole frame, limits of the module docstring."""

    size = 6

    config: SurfaceContactConfig

    def __init__(self, name: str, sole: SoleSpec, friction: float, config: SurfaceContactConfig | None = None) -> None:
        super().__init__(name, friction, config or SurfaceContactConfig())
        config = self.config
        self.sole = sole
        self.cop_margin = config.cop_margin
        self._local = self._rows(config.cop_margin)

    def set_cop_margin(self, margin: float) -> None:
        """Keep the CoP ``margin`` (m) inside the sole's edges from now on, in place of the config's."""
        self._local = self._rows(margin)
        self.cop_margin = margin

    def _rows(self, m: float) -> np.ndarray:
        """Rows on the local wrench (fx, fy, fz, mx, my, mz), sole frame, with CoP margin ``m``; bounds come per
        tick."""
        config, sole, name = self.config, self.sole, self.name
        mu = self.friction / math.sqrt(2.0)
        if m < 0.0:
            raise ContactError(f"contact {name!r}: cop_margin must be >= 0, got {m}")
        (x0, x1), (y0, y1) = (sole.x_range[0] + m, sole.x_range[1] - m), (sole.y_range[0] + m, sole.y_range[1] - m)
        if x0 >= x1 or y0 >= y1:
            raise ContactError(f"contact {name!r}: cop_margin {m} m leaves no sole")
        mt = config.torsion_coefficient
        return np.array(
            [
                [0, 0, -1, 0, 0, 0],  # -fz <= -f_min
                [0, 0, 1, 0, 0, 0],  # fz <= f_max
                [1, 0, -mu, 0, 0, 0],
                [-1, 0, -mu, 0, 0, 0],
                [0, 1, -mu, 0, 0, 0],
                [0, -1, -mu, 0, 0, 0],
                [0, 0, x0, 0, 1, 0],  # x_min fz + my <= 0  (CoP_x = -my / fz >= x_min)
                [0, 0, -x1, 0, -1, 0],  # -my <= x_max fz
                [0, 0, y0, -1, 0, 0],  # y_min fz <= mx    (CoP_y = mx / fz)
                [0, 0, -y1, 1, 0, 0],  # mx <= y_max fz
                [0, 0, -mt, 0, 0, 1],
                [0, 0, -mt, 0, 0, -1],
            ],
            dtype=float,
        )

    def constraint_matrix(self, rotation: np.ndarray) -> np.ndarray:
        # the local rows act on (R^T f, R^T m): each half of a row times R^T
        out = np.empty_like(self._local)
        _turn(self._local, rotation, out, 0, 0)
        return out

    def write_constraint_matrix(self, rotation: np.ndarray, out: np.ndarray, row: int, column: int) -> None:
        _turn(self._local, rotation, out, row, column)

    def normal_force(self, wrench: np.ndarray, rotation: np.ndarray) -> float:
        return float(rotation[:, 2] @ wrench[:3])


@kernel
def _turn(local: np.ndarray, rotation: np.ndarray, out: np.ndarray, row: int, column: int) -> None:
    """Rows on the local wrench (f, m) as rows on the world-aligned one, each half of a row times R^T, written
    into ``out`` from ``(row, column)`` on."""
    for i in range(local.shape[0]):
        for half in (0, 3):
            for j in range(3):
                out[row + i, column + half + j] = (
                    local[i, half] * rotation[j, 0]
                    + local[i, half + 1] * rotation[j, 1]
                    + local[i, half + 2] * rotation[j, 2]
                )


class PointContact(Contact):
    """A hand: 3D force at a point on a surface with outward normal ``normal`` (world frame, pointing from
    the surface into the robot)."""

    size = 3
    turns_with_frame = False

    def __init__(self, name: str, normal: np.ndarray, friction: float, config: ContactConfig | None = None) -> None:
        super().__init__(name, friction, config or ContactConfig())
        n = np.asarray(normal, dtype=float)
        if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) < 1e-9:
            raise ContactError(f"contact {name!r}: normal must be a non-zero 3-vector")
        self.normal = n / np.linalg.norm(n)
        t1, t2 = _tangents(self.normal)
        mu = friction / math.sqrt(2.0)
        self._world = np.array(
            [
                -self.normal,
                self.normal,
                t1 - mu * self.normal,
                -t1 - mu * self.normal,
                t2 - mu * self.normal,
                -t2 - mu * self.normal,
            ]
        )

    def constraint_matrix(self, rotation: np.ndarray) -> np.ndarray:
        return self._world

    def normal_force(self, wrench: np.ndarray, rotation: np.ndarray) -> float:
        return float(self.normal @ wrench)
