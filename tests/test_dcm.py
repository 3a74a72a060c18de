"""DCM closed forms against numerical integration of the DCM dynamics xidot = (xi - v)/b."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from upright.control import dcm


def _integrate_dcm(xi0: float, v0: float, v_t: float, horizon: float, b: float) -> float:
    """xi(T) under a VRP linear from v0 to v_t, by an adaptive Runge-Kutta integration."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        v = v0 + (v_t - v0) * t / horizon
        return (y - v) / b

    sol = solve_ivp(rhs, (0.0, horizon), [xi0], rtol=1e-11, atol=1e-13)
    return float(sol.y[0, -1])


CASES = [(0.3, 0.28, 0.45, -0.02), (0.6, 0.3, 0.2, 0.0), (1.0, 0.25, -0.1, 0.05), (0.2, 0.32, 0.9, 0.86)]


@pytest.mark.parametrize(("horizon", "b", "v0", "v_t"), CASES)
def test_eq14_coefficients_against_integration(horizon: float, b: float, v0: float, v_t: float) -> None:
    al, be, ga = dcm.coefficients(horizon, b)
    assert al > 0 and be > 0 and ga > 0
    assert al + be + ga == pytest.approx(1.0, abs=1e-14)
    xi_t = v_t + 0.07  # a final DCM apart from the final VRP: (14) in full
    xi0 = al * v0 + be * v_t + ga * xi_t
    assert _integrate_dcm(xi0, v0, v_t, horizon, b) == pytest.approx(xi_t, abs=1e-8)


@pytest.mark.parametrize(("horizon", "b", "v0", "v_t"), CASES)
def test_eq16_cutoff_reaches_the_final_vrp_in_the_horizon(horizon: float, b: float, v0: float, v_t: float) -> None:
    a = dcm.alpha(horizon, b)
    xi_cut = float(dcm.cutoff_dcm(v0, v_t, a))
    assert _integrate_dcm(xi_cut, v0, v_t, horizon, b) == pytest.approx(v_t, abs=1e-8)
    # Starting a little ahead of the cutoff the DCM ends ahead of v_T, a little behind it ends behind.
    assert _integrate_dcm(xi_cut + 1e-3, v0, v_t, horizon, b) > v_t
    assert _integrate_dcm(xi_cut - 1e-3, v0, v_t, horizon, b) < v_t


@pytest.mark.parametrize(("horizon", "b"), [(0.3, 0.28), (0.8, 0.3)])
def test_eq18_final_height_is_where_the_dcm_comes_to_rest(horizon: float, b: float) -> None:
    a = dcm.alpha(horizon, b)
    xi_z0, v_z0 = 0.93, 0.80
    z_f = dcm.final_height(xi_z0, v_z0, a)
    assert _integrate_dcm(xi_z0, v_z0, z_f, horizon, b) == pytest.approx(z_f, abs=1e-8)
    plan = dcm.LinearVrpPlan(xi0=xi_z0, v0=v_z0, v_final=z_f, horizon=horizon, b=b)
    assert plan.xi(horizon) == pytest.approx(z_f, abs=1e-9)
    assert plan.xi(horizon + 1.0) == pytest.approx(z_f, abs=1e-9)
    assert plan.xi(0.0) == pytest.approx(xi_z0, abs=1e-12)


def test_eq17_fires_when_the_dcm_crosses_the_cutoff() -> None:
    """An analytic CoM pushed back toward the feet with the smoothed acceleration of (25),
    xddot = -K t / (t + K_t): (17) first holds at the tick where xi crosses xi_cutoff, found by bisection on the
    closed form. With TORO's numbers (b = 0.29 s, K = 5 m/s^2, K_t = 0.05 s, the CoM 0.25 m ahead) and the
    T-bar of 0.15 s that the scenarios use, that is 0.143 s into the push at 0.379 m/s (the README's figure;
    the paper's TORO switched 0.22 s into its push at up to 0.44 m/s, with a push short of K)."""
    b, horizon, k, kt = 0.29, 0.15, 5.0, 0.05
    a = dcm.alpha(horizon, b)
    x0 = 0.25

    def state(t: float) -> tuple[float, float]:
        log = math.log((t + kt) / kt)
        xdd = -k * t / (t + kt)
        xd = -k * (t - kt * log)
        x = x0 - k * (0.5 * t * t - kt * ((t + kt) * log - t))
        return x + b * xd, x - b * b * xdd

    def gap(t: float) -> float:
        xi, v = state(t)
        return float(dcm.cutoff_dcm(v, 0.0, a)) - xi

    lo, hi = 0.0, 1.0
    assert gap(lo) < 0 < gap(hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) < 0 else (lo, mid)
    crossing = hi
    dt = 1e-3
    fired = next(i * dt for i in range(2000) if dcm.switch_condition(*state(i * dt), 0.0, a))
    assert crossing <= fired < crossing + dt
    speed = -k * (crossing - kt * math.log((crossing + kt) / kt))
    assert crossing == pytest.approx(0.1433, abs=5e-4) and speed == pytest.approx(-0.3786, abs=5e-4)


def test_com_follows_the_planned_dcm() -> None:
    b, horizon = 0.3, 0.5
    a = dcm.alpha(horizon, b)
    v0, x0, xd0 = 0.15, 0.1, -0.3
    xi0 = x0 + b * xd0
    vf = dcm.final_height(xi0, v0, a)  # same algebra on any axis
    plan = dcm.LinearVrpPlan(xi0=xi0, v0=v0, v_final=vf, horizon=horizon, b=b)
    x, t, dt = x0, 0.0, 1e-4
    for _ in range(int(3.0 / dt)):
        x, xd, xdd = plan.com_step(x, t, dt)
        t += dt
    assert x == pytest.approx(vf, abs=1e-4) and abs(xd) < 1e-3
    assert dcm.time_constant(0.85) == pytest.approx(math.sqrt(0.85 / 9.81))
