"""The sensing chain: the Levant differentiator's accuracy, noise, quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.base import Measurement
from controller.sensing import NOISE_BLOCK, LevantDifferentiator, Sensing, quantise

# y = A sin(w t): |y'''| = A w^3 = 8 m/s^3 below L = 100, so the differentiator is exact in
# continuous time and its discrete errors come from sampling only.
A, W, L = 1.0, 2.0, 100.0


def _errors(Ts: float, taylor: bool = True) -> np.ndarray:
    diff = LevantDifferentiator(L, Ts, taylor=taylor)
    n = round(4.0 / Ts)
    err = np.empty((n, 3))
    for k in range(n):
        t = k * Ts
        z = diff.update(A * math.sin(W * t))
        err[k] = (
            z[0] - A * math.sin(W * t),
            z[1] - A * W * math.cos(W * t),
            z[2] + A * W * W * math.sin(W * t),
        )
    settled = np.arange(n) * Ts >= 2.0  # past the convergence from z1 = z2 = 0
    return np.abs(err[settled]).max(axis=0)


def test_differentiator_accuracy_orders() -> None:
    # Levant: |z_i - y^(i)| <= mu_i L Ts^(3-i), so halving Ts divides the errors by 8, 4, 2.
    coarse, fine = _errors(1e-3), _errors(5e-4)
    ratios = coarse / fine
    assert 6.5 < ratios[0] < 10.0
    assert 3.2 < ratios[1] < 5.0
    assert 1.6 < ratios[2] < 2.5
    assert fine[2] < 0.2 * A * W * W  # and the estimate is an estimate


def test_plain_euler_loses_the_velocity_order() -> None:
    # Why the Taylor term is there: without it the velocity error is only first order.
    ratio = _errors(1e-3, taylor=False)[1] / _errors(5e-4, taylor=False)[1]
    assert 1.6 < ratio < 2.6


def test_differentiator_initialisation_and_reset() -> None:
    diff = LevantDifferentiator(1e3, 2e-4)
    assert diff.update(0.013) == (0.013, 0.0, 0.0)
    diff.update(0.02)
    diff.reset()
    assert diff.update(-0.004) == (-0.004, 0.0, 0.0)
    with pytest.raises(ValueError, match="L"):
        LevantDifferentiator(0.0, 2e-4)


def test_ideal_sensing_is_the_bench() -> None:
    m = Measurement(0.01, 0.2, -1.5, 5e5, 4e5)
    assert tuple(Sensing("ideal").measure(m)) == tuple(m)


def test_differentiated_sensing_reads_y_only() -> None:
    s = Sensing("differentiator", Ts=2e-4, L=1e3)
    first = s.measure(Measurement(0.01, 0.5, 3.0, 5e5, 4e5))
    assert first == (0.01, 0.0, 0.0, 5e5, 4e5)  # the bench's v and a are not used


def test_noise_is_seeded_independent_and_has_its_std() -> None:
    n = 3 * NOISE_BLOCK + 17  # crosses block boundaries
    m = Measurement(0.0, 0.0, 0.0, 5e5, 5e5)

    def record(**kw: float) -> np.ndarray:
        s = Sensing("ideal", seed=7, **kw)
        return np.array([s.measure(m) for _ in range(n)])

    a, b = record(y_noise=1e-5), record(y_noise=1e-5)
    np.testing.assert_array_equal(a, b)
    assert np.std(a[:, 0]) == pytest.approx(1e-5, rel=0.05)
    assert np.all(a[:, 3] == 5e5)
    with_p = record(y_noise=1e-5, p_noise=2e3)
    np.testing.assert_array_equal(with_p[:, 0], a[:, 0])  # pressure noise leaves y's stream alone
    assert np.std(with_p[:, 3]) == pytest.approx(2e3, rel=0.05)
    assert abs(np.corrcoef(with_p[:, 3], with_p[:, 4])[0, 1]) < 0.05
    other = Sensing("ideal", seed=8, y_noise=1e-5)
    assert other.measure(m)[0] != a[0, 0]


def test_reset_replays_the_noise() -> None:
    s = Sensing("differentiator", y_noise=1e-5, seed=3)
    m = Measurement(0.0, 0.0, 0.0, 5e5, 5e5)
    first = [s.measure(m) for _ in range(50)]
    s.reset()
    assert [s.measure(m) for _ in range(50)] == first


def test_quantisation() -> None:
    assert quantise(0.0149, 0.01) == pytest.approx(0.01)
    assert quantise(-0.0151, 0.01) == pytest.approx(-0.02)
    assert quantise(0.015, 0.01) == pytest.approx(0.02)  # half-way rounds up
    s = Sensing("ideal", y_quant=1e-5, p_quant=1e3)
    y, _, _, p_P, _ = s.measure(Measurement(1.23456e-3, 0.0, 0.0, 512345.0, 5e5))
    assert y == pytest.approx(1.23e-3, abs=1e-12)
    assert p_P == pytest.approx(512000.0)
    assert math.isnan(s.measure(Measurement(math.nan, 0.0, 0.0, 5e5, 5e5))[0])


def test_sensing_refuses_bad_settings() -> None:
    with pytest.raises(ValueError, match="mode"):
        Sensing("kalman")
    with pytest.raises(ValueError, match="y_noise"):
        Sensing("ideal", y_noise=-1.0)
