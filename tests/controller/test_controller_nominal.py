"""The nominal model Psi_nom, Phi_nom (docs/model.md §4) and its use by the sliding-mode controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.base import Measurement, Reference
from controller.laws import Linear, Twisting, homogeneous_omega
from controller.nominal import NominalModel, nominal_model, nominal_parameters
from controller.sensing import Sensing
from controller.sliding import SlidingModeController
from fmu_plant import physics

P = physics.bench_defaults()
LAM = 15.0


def direct_terms(y, v, p_P, p_N, s):
    """Psi_nom and Phi_nom(s) written from docs/model.md §4 on physics.flow_terms_poly at T = 293."""
    M, S, k, r, T, b_v = P["M"], P["S"], P["k"], P["r"], 293.0, P["b_v"]
    V_P, V_N = P["V0"] + S * y, P["V0"] - S * y
    phi_P, plus_P, minus_P = physics.flow_terms_poly(p_P, T, P["C_max"], P["C_leak"], P["u_max"])
    phi_N, plus_N, minus_N = physics.flow_terms_poly(p_N, T, P["C_max"], P["C_leak"], P["u_max"])
    Psi = (
        S * k * r * T / M * (phi_P / V_P - phi_N / V_N)
        - S**2 * k * v / M * (p_P / V_P + p_N / V_N)
        + (M * LAM - b_v) / M**2 * (S * (p_P - p_N) - b_v * v)
    )
    psi_P = plus_P if s > 0 else minus_P
    psi_N = minus_N if s > 0 else plus_N  # chamber N sees -s
    Phi = S * k * r * T / M * (psi_P / V_P + psi_N / V_N)
    return Psi, Phi


def test_nominal_parameters_are_spec_2_2() -> None:
    p = nominal_parameters()
    assert p["flow_model"] == "polynomial"
    assert (p["phi_scale"], p["psi_scale"], p["F_c"], p["tau_valve"], p["T"]) == (1.0, 1.0, 0.0, 0.0, 293.0)
    assert p["M"] == P["M"] and p["C_max"] == P["C_max"]


def test_phi_nom_positive_over_the_operating_domain() -> None:
    model = nominal_model()
    p = np.linspace(1e5, 7e5, 25)
    y = np.linspace(-0.072, 0.072, 13)
    pP, pN, yy = np.meshgrid(p, p, y, indexing="ij")
    for s in (-1.0, 0.0, 1.0):
        assert np.all(model.Phi(yy, pP, pN, s) > 0.0)


@pytest.mark.parametrize(
    "y, v, p_P, p_N", [(0.0, 0.0, 5.3e5, 5.3e5), (0.05, -0.3, 6.8e5, 1.2e5), (-0.07, 0.9, 1.5e5, 6.5e5)]
)
def test_psi_phi_match_a_direct_evaluation_on_flow_terms_poly(y, v, p_P, p_N) -> None:
    model = nominal_model()
    for s in (1.0, -1.0):
        Psi, Phi = direct_terms(y, v, p_P, p_N, s)
        assert model.Psi(y, v, p_P, p_N, 0.0, 0.0, LAM) == pytest.approx(Psi, rel=1e-12)
        assert model.Phi(y, p_P, p_N, s) == pytest.approx(Phi, rel=1e-12)
    assert model.Phi(y, p_P, p_N, 0.0) == pytest.approx(
        0.5 * (model.Phi(y, p_P, p_N, 1.0) + model.Phi(y, p_P, p_N, -1.0))
    )
    assert model.Psi(y, v, p_P, p_N, 2.0, 3.0, LAM) == pytest.approx(
        direct_terms(y, v, p_P, p_N, 1)[0] - 3.0 - LAM * 2.0
    )


def test_psi_branch_selection() -> None:
    # Near supply in P and near exhaust in N, psi_plus(p_P) is small and psi_minus(p_P) large:
    # the two branches differ markedly, so picking the wrong one would show.
    model = nominal_model()
    y, p_P, p_N = 0.0, 6.9e5, 1.1e5
    _, plus_P, minus_P = physics.flow_terms_poly(p_P, 293.0, P["C_max"], P["C_leak"], P["u_max"])
    _, plus_N, minus_N = physics.flow_terms_poly(p_N, 293.0, P["C_max"], P["C_leak"], P["u_max"])
    g = model.flow_gain / P["V0"]
    assert model.Phi(y, p_P, p_N, 1.0) == pytest.approx(g * (plus_P + minus_N))
    assert model.Phi(y, p_P, p_N, -1.0) == pytest.approx(g * (minus_P + plus_N))
    assert model.Phi(y, p_P, p_N, -1.0) > 3.0 * model.Phi(y, p_P, p_N, 1.0)


def test_true_model_uses_the_bench_flow_model_and_scales() -> None:
    iso = NominalModel({"flow_model": "iso6358", "psi_scale": 0.95, "phi_scale": 1.15, "T": 303.0})
    _, plus, minus = physics.flow_terms_iso(4e5, 303.0, P["C_max"], P["C_leak"], P["u_max"])
    gain = P["S"] * P["k"] * P["r"] * 303.0 / P["M"]
    assert iso.Phi(0.0, 4e5, 4e5, 1.0) == pytest.approx(0.95 * gain * (plus + minus) / P["V0"], rel=1e-12)
    poly_scaled = NominalModel({**nominal_parameters(), "psi_scale": 0.9})
    assert poly_scaled.Phi(0.01, 3e5, 5e5, -1.0) == pytest.approx(
        0.9 * nominal_model().Phi(0.01, 3e5, 5e5, -1.0)
    )
    with pytest.raises(ValueError, match="flow_model"):
        NominalModel({"flow_model": "isentropic"})


# --- the controller's per-sample path ----------------------------------------------------------


def _controller(policy, **kw) -> SlidingModeController:
    ctrl = SlidingModeController(policy, sensing=Sensing("ideal", Ts=2e-4), **kw)
    ctrl.reset()
    return ctrl


def test_step_is_eq5_on_the_nominal_model() -> None:
    rng = np.random.default_rng(1)
    ctrl = _controller(Linear())
    model = nominal_model()
    for _ in range(200):
        y = rng.uniform(-0.07, 0.07)
        m = Measurement(
            y, rng.uniform(-1, 1), rng.uniform(-20, 20), rng.uniform(1e5, 7e5), rng.uniform(1e5, 7e5)
        )
        ref = Reference(*rng.uniform(-0.04, 0.04, 4))
        out = ctrl.step(0.0, m, ref)
        sigma = m.v - ref.dy + LAM * (m.y - ref.y)
        sigma_dot = m.a - ref.ddy + LAM * (m.v - ref.dy)
        nu = -model.Psi(m.y, m.v, m.p_P, m.p_N, ref.ddy, ref.dddy, LAM) + homogeneous_omega(
            sigma, sigma_dot, 1.0, 3000.0, 1500.0
        )
        u = min(10.0, max(-10.0, nu / model.Phi(m.y, m.p_P, m.p_N, math.copysign(1.0, nu))))
        assert (out.sigma, out.sigma_dot) == pytest.approx((sigma, sigma_dot), rel=1e-12, abs=1e-12)
        assert out.u == pytest.approx(u, rel=1e-10, abs=1e-12)
        assert (out.alpha, out.v_hat, out.a_hat) == (1.0, m.v, m.a)


def test_nu_zero_gives_u_zero() -> None:
    # y = y_ref, v = a = 0, equal pressures, zero reference: sigma = sigma_dot = 0 and Psi_nom = 0,
    # so nu = 0 exactly; twisting must give omega = 0 there (sign(0) = 0, not 0**0 = 1).
    m, ref = Measurement(0.0, 0.0, 0.0, 4e5, 4e5), Reference(0.0, 0.0, 0.0, 0.0)
    for policy in (Twisting(), Linear()):
        assert _controller(policy).step(0.0, m, ref).u == 0.0


def test_saturation_at_u_max() -> None:
    ref = Reference(0.0, 0.0, 0.0, 0.0)
    model = nominal_model()
    for y, sign_u in ((-0.05, 1.0), (0.05, -1.0)):
        m = Measurement(y, 0.0, 0.0, 5e5, 5e5)
        free = _controller(Twisting()).step(0.0, m, ref).u
        assert free == pytest.approx(
            (-sign_u * -3000.0 - model.Psi(y, 0.0, 5e5, 5e5, 0.0, 0.0, LAM)) / model.Phi(y, 5e5, 5e5, sign_u)
        )
        assert 1.0 < abs(free) < 10.0
        assert _controller(Twisting(), u_max=1.0).step(0.0, m, ref).u == sign_u * 1.0


def test_nan_measurement_reaches_the_command() -> None:
    out = _controller(Twisting()).step(
        0.0, Measurement(math.nan, 0.0, 0.0, 5e5, 5e5), Reference(0.0, 0.0, 0.0, 0.0)
    )
    assert math.isnan(out.u)

