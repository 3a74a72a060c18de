"""The CoM wrench limited to the feet (control/cmp.py): its CoP lies where it says, on the usable range, by a
single ground force; the priorities between moment and force; the wrench QP then reproduces it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from upright.control.balance import foot_contacts
from upright.control.cmp import CmpLimitConfig, CmpLimitError, limit_com_wrench, support_range
from upright.control.contacts import SurfaceContactConfig
from upright.control.wrench_qp import WrenchDistribution
from upright.model import RobotModel

RANGES = ((-0.08, 0.07), (-0.12, 0.12))
COM = np.array([0.01, 0.0, 0.9])
G = 9.81


def _ground_force_moment(wrench: np.ndarray, com: np.ndarray, point_xy: np.ndarray) -> np.ndarray:
    """Horizontal moment about the CoM left over when the wrench's force acts at ``point_xy`` on the ground
    (z = 0): zero when that point is the wrench's CoP."""
    arm = np.array([point_xy[0], point_xy[1], 0.0]) - com
    return (wrench[3:] - np.cross(arm, wrench[:3]))[:2]


def _wrench(fx: float, my: float, fy: float = 0.0, mx: float = 0.0) -> np.ndarray:
    return np.array([fx, fy, 880.0, mx, my, 0.3])


def test_a_wrench_the_feet_can_make_is_left_as_it_is() -> None:
    w = _wrench(-20.0, -5.0)
    out = limit_com_wrench(w, COM, np.zeros(3), np.zeros(2), RANGES, 0.0, CmpLimitConfig())
    assert not out.active
    np.testing.assert_array_equal(out.wrench, w)
    assert np.allclose(_ground_force_moment(w, COM, out.cop_needed), 0.0, atol=1e-9)  # the CoP it reports


@pytest.mark.parametrize("seed", range(5))
def test_the_limited_wrench_is_one_ground_force_at_a_cop_on_the_usable_range(seed: int) -> None:
    rng = np.random.default_rng(seed)
    config = CmpLimitConfig(max_offset=rng.uniform(0.0, 0.3), dcm_gain=rng.uniform(0.0, 2.0))
    for _ in range(50):
        w = _wrench(*rng.normal(0.0, [150.0, 60.0, 80.0, 40.0]))
        com = COM + np.array([*rng.normal(0.0, 0.04, 2), 0.0])
        vel = np.array([*rng.normal(0.0, 0.3, 2), 0.0])
        out = limit_com_wrench(w, com, vel, np.zeros(2), RANGES, 0.0, config)
        (x0, x1), (y0, y1) = RANGES
        assert x0 - 1e-12 <= out.cop[0] <= x1 + 1e-12 and y0 - 1e-12 <= out.cop[1] <= y1 + 1e-12
        assert np.allclose(_ground_force_moment(out.wrench, com, out.cop), 0.0, atol=1e-9)
        assert out.wrench[2] == w[2] and out.wrench[5] == w[5]  # normal force and yaw moment untouched
        assert np.all(np.abs(out.cmp_offset) <= config.max_offset + 1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_with_the_angular_momentum_the_moment_stays_within_max_offset(seed: int) -> None:
    rng = np.random.default_rng(seed)
    config = CmpLimitConfig(max_offset=rng.uniform(0.0, 0.3), dcm_gain=rng.uniform(0.0, 2.0), momentum=True)
    for _ in range(50):
        w = _wrench(*rng.normal(0.0, [150.0, 60.0, 80.0, 40.0]))
        com = COM + np.array([*rng.normal(0.0, 0.04, 2), 0.0])
        vel = np.array([*rng.normal(0.0, 0.3, 2), 0.0])
        out = limit_com_wrench(w, com, vel, np.zeros(2), RANGES, 0.0, config, rng.normal(0.0, 5.0, 3))
        assert np.allclose(_ground_force_moment(out.wrench, com, out.cop), 0.0, atol=1e-9)
        if out.active:
            shift = np.array([out.wrench[4], -out.wrench[3]]) / out.wrench[2]  # r - p per axis
            limited = out.cop != out.cop_needed
            assert np.all(np.abs(shift[limited]) <= config.max_offset + 1e-12)


def test_with_the_dcm_inside_the_moment_is_kept_and_the_force_gives_way() -> None:
    """A DCM well inside the range: holding the CoP at the edge with the desired moment keeps the DCM
    converging, so the moment stays as desired and only the force is cut."""
    w = _wrench(-200.0, -20.0)  # needs a CoP ahead of the toes
    out = limit_com_wrench(w, COM, np.zeros(3), np.zeros(2), RANGES, 0.0, CmpLimitConfig(dcm_gain=0.0))
    assert out.active and out.cop[0] == RANGES[0][1]
    assert out.wrench[4] == pytest.approx(w[4]) and out.cmp_offset[0] == 0.0
    assert -200.0 < out.wrench[0] < 0.0


def test_with_the_dcm_beyond_the_edge_the_moment_gives_way_to_bring_it_back() -> None:
    """DCM 2 cm beyond the usable front edge: the CMP goes to xi + kappa (xi - edge), which brings the DCM
    back to the edge at the rate omega kappa (the angular momentum of (20), (1 + kappa) times), and the moment
    deviates by f_z times the CMP-CoP offset."""
    vel = np.array([(0.09 - COM[0]) * np.sqrt(G / COM[2]), 0.0, 0.0])  # DCM at x = 0.09
    w = _wrench(-300.0, -30.0)
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=1.0, dcm_gain=0.5))
    assert out.dcm[0] == pytest.approx(0.09)
    r = COM[0] - COM[2] * out.wrench[0] / out.wrench[2]
    assert r == pytest.approx(0.09 + 0.5 * (0.09 - RANGES[0][1]))
    omega = np.sqrt(G / COM[2])
    xi_rate = omega * (out.dcm[0] - r)  # xi' = omega (xi - r), the DCM dynamics with this CMP
    assert xi_rate == pytest.approx(-omega * 0.5 * (0.09 - RANGES[0][1]))
    assert out.wrench[4] == pytest.approx(out.wrench[2] * (r - RANGES[0][1]))  # tau_y = f_z (r - p)
    assert out.wrench[4] > 0.0 > w[4]


def test_with_the_dcm_inside_the_cmp_goes_no_further_than_the_edge() -> None:
    """DCM 1 cm inside the edge, desired moment pulling the CoP ahead: the CoP at the edge with no moment
    (CMP = CoP) already brings the DCM back; the moment gives way only that far."""
    vel = np.array([(0.06 - COM[0]) * np.sqrt(G / COM[2]), 0.0, 0.0])
    w = _wrench(-300.0, -60.0)
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=1.0, dcm_gain=1.0))
    r = COM[0] - COM[2] * out.wrench[0] / out.wrench[2]
    assert r == pytest.approx(RANGES[0][1]) and out.wrench[4] == pytest.approx(0.0, abs=1e-9)


def test_the_moment_deviation_is_bounded_by_max_offset() -> None:
    vel = np.array([(0.2 - COM[0]) * np.sqrt(G / COM[2]), 0.0, 0.0])  # DCM far out
    w = _wrench(-400.0, -50.0)
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=0.02))
    assert out.cmp_offset[0] == pytest.approx(0.02)
    assert out.wrench[4] - w[4] == pytest.approx(0.02 * w[2])


def test_sideways_the_same_rules_hold_with_the_roll_moment() -> None:
    vel = np.array([0.0, (-0.15 - COM[1]) * np.sqrt(G / COM[2]), 0.0])  # DCM 3 cm beyond the right edge
    w = _wrench(0.0, 0.0, fy=300.0, mx=10.0)
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=1.0, dcm_gain=1.0))
    assert out.cop[1] == RANGES[1][0]
    r_y = COM[1] - COM[2] * out.wrench[1] / out.wrench[2]
    assert r_y == pytest.approx(-0.15 - 1.0 * 0.03)
    assert np.allclose(_ground_force_moment(out.wrench, COM, out.cop), 0.0, atol=1e-9)


def test_limits_are_checked() -> None:
    with pytest.raises(CmpLimitError):
        CmpLimitConfig(max_offset=-0.1)
    with pytest.raises(CmpLimitError):
        CmpLimitConfig(momentum=True, momentum_time=0.0)


MOMENTUM = CmpLimitConfig(max_offset=1.0, dcm_gain=1.0, momentum=True, momentum_time=0.3, dcm_margin=0.02)


def _cmp_x(out) -> float:  # noqa: ANN001
    return float(COM[0] - COM[2] * out.wrench[0] / out.wrench[2])


def test_giving_the_angular_momentum_back_over_T_shifts_the_dcm_by_beta_l() -> None:
    """The closed form behind ``eta = xi + beta l``, against integration: with the CMP-CoP offset
    ``-(l / T) exp(-s / T)`` (the angular momentum ``l`` given back over T) the DCM that starts ``beta l``
    inside the CoP comes to rest on it, and one that starts 5 mm off does not."""
    from scipy.integrate import solve_ivp

    omega, big_t, ell, p = np.sqrt(G / COM[2]), 0.3, 0.02, 0.07
    beta = omega / (1.0 + omega * big_t)

    def final(xi0: float) -> float:
        rhs = lambda s, xi: omega * (xi - (p - (ell / big_t) * np.exp(-s / big_t)))  # noqa: E731
        return float(solve_ivp(rhs, (0.0, 3.0), [xi0], rtol=1e-10, atol=1e-12).y[0, -1])

    assert final(p - beta * ell) == pytest.approx(p, abs=1e-4)
    assert abs(final(p - beta * ell + 0.005) - p) > 0.1


def test_with_the_angular_momentum_the_cmp_makes_eta_converge_to_its_target() -> None:
    """DCM 1 cm beyond the front edge with forward angular momentum (the trunk still pitching on): the CMP
    goes where ``eta' = omega xi - beta p - (omega - beta) r`` equals ``-omega kappa (eta - t)``, ``t`` the
    target 2 cm inside the edge (the reference DCM, at 0, is further in); that CMP lies beyond the one the DCM
    alone asks (the debt of the angular momentum)."""
    omega = np.sqrt(G / COM[2])
    xi = RANGES[0][1] + 0.01
    vel = np.array([(xi - COM[0]) * omega, 0.0, 0.0])
    w = _wrench(-300.0, -30.0)
    momentum = np.array([0.0, 8.0, 0.0])  # kg m^2/s about +y: the trunk pitching forward
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, MOMENTUM, momentum)
    beta = omega / (1.0 + omega * MOMENTUM.momentum_time)
    eta = xi + beta * momentum[1] / w[2]
    assert out.momentum_dcm[0] == pytest.approx(eta)
    r, p = _cmp_x(out), out.cop[0]
    assert p == RANGES[0][1]
    target = RANGES[0][1] - MOMENTUM.dcm_margin
    assert omega * xi - beta * p - (omega - beta) * r == pytest.approx(-omega * MOMENTUM.dcm_gain * (eta - target))
    alone = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, MOMENTUM, np.zeros(3))
    assert r > _cmp_x(alone) > p
    assert out.wrench[4] == pytest.approx(w[2] * (r - p))  # tau_y = f_z (r - p)


def test_with_the_angular_momentum_inside_the_edge_the_trunk_may_give_it_back() -> None:
    """DCM 3 cm inside the edge, the trunk pitching forward and its spring asking the moment back (the CoP
    that needs lies beyond the toes): the DCM alone pins the CMP on the CoP (no moment at all, the rule
    without the angular momentum); with it, the moment may be negative as far as ``eta`` still converges to
    its target, and the CMP goes behind the CoP."""
    omega = np.sqrt(G / COM[2])
    xi = RANGES[0][1] - 0.03
    vel = np.array([(xi - COM[0]) * omega, 0.0, 0.0])
    w = _wrench(-300.0, -150.0)  # the spring asks 150 N m back
    momentum = np.array([0.0, 4.0, 0.0])
    old = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=1.0), momentum)
    assert _cmp_x(old) == pytest.approx(RANGES[0][1]) and old.wrench[4] == pytest.approx(0.0, abs=1e-9)
    out = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, MOMENTUM, momentum)
    assert w[4] < out.wrench[4] < 0.0  # part of the spring's moment, not all of it


def test_with_the_angular_momentum_max_offset_bounds_the_moment_itself() -> None:
    """The spring asks 400 N m back (the CMP 0.45 m behind the CoP) with the DCM beyond the edge: the old
    rule bounds the deviation from that moment, so the CMP stays 0.25 m behind the CoP and the DCM runs out;
    with the angular momentum the moment is bounded (|r - p| <= max_offset) and the CMP is ahead of the CoP."""
    omega = np.sqrt(G / COM[2])
    vel = np.array([(RANGES[0][1] + 0.01 - COM[0]) * omega, 0.0, 0.0])
    w = _wrench(-300.0, -400.0)
    old = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, CmpLimitConfig(max_offset=0.2), np.zeros(3))
    assert _cmp_x(old) - old.cop[0] == pytest.approx(-400.0 / w[2] + 0.2)
    new = limit_com_wrench(w, COM, vel, np.zeros(2), RANGES, 0.0, replace(MOMENTUM, max_offset=0.2), np.zeros(3))
    assert 0.0 < _cmp_x(new) - new.cop[0] <= 0.2 + 1e-12


def test_the_qp_reproduces_the_limited_wrench_but_not_the_desired_one(talos: RobotModel) -> None:
    """Talos standing: a desired wrench whose CoP lies 5 cm beyond the toes is not what the QP delivers; the
    limited one is, to the regularization's precision, with every contact row holding."""
    q = talos.standing_configuration()
    terms = talos.update(q, np.zeros(talos.nv))
    contacts = foot_contacts(talos, 0.8, SurfaceContactConfig(cop_margin=0.01))
    kin = [terms.contacts[c.name] for c in contacts]
    corners = []
    for c, k in zip(contacts, kin, strict=True):
        (x0, x1), (y0, y1) = c.sole.x_range, c.sole.y_range
        corners += [
            k.position + k.rotation @ np.array([x, y, 0.0])
            for x in (x0 + 0.01, x1 - 0.01)
            for y in (y0 + 0.01, y1 - 0.01)
        ]
    x_range, y_range, ground = support_range(np.array(corners))
    weight = talos.mass * G
    desired = np.array([-150.0, 0.0, weight, 0.0, -40.0, 0.0])
    out = limit_com_wrench(desired, terms.com, np.zeros(3), np.zeros(2), (x_range, y_range), ground, CmpLimitConfig())
    assert out.active
    qp = WrenchDistribution()
    jprime = np.vstack([k.joint_jacobian for k in kin])
    solve = lambda w: qp.solve(  # noqa: E731
        contacts,
        np.vstack([k.adjoint for k in kin]),
        [k.rotation for k in kin],
        jprime,
        w,
        np.zeros(talos.n_joints),
        10 * talos.effort_limit,
        0.0,
    )
    raw, limited = solve(desired), solve(out.wrench)
    assert np.abs(raw.com_wrench - desired).max() > 20.0
    assert np.abs(limited.com_wrench - out.wrench).max() < 0.5
    assert limited.max_violation <= 1e-6
