"""The portable elementary functions (fmu_plant/c/portable_math.h, docs/model.md §5.1): accurate,
exact at their special values, and one code for scalars, arrays, the FMUs and the noise."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from fmu_plant import portable

RNG = np.random.default_rng(20261222)


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place between doubles of one sign."""
    return np.abs(np.asarray(a, float).view(np.int64) - np.asarray(b, float).view(np.int64))


#: function, arguments on the ranges the models use and beyond, the C library's function, the
#: largest distance in ulp measured from it (the C library's own error is below 1 ulp)
CASES = [
    ("exp", np.concatenate([RNG.uniform(-745, 709, 100_000), RNG.uniform(-1, 1, 100_000)]), math.exp, 1),
    ("log", np.concatenate([np.exp(RNG.uniform(-700, 700, 100_000)), RNG.uniform(0, 2, 100_000)]), math.log, 1),
    ("tanh", np.concatenate([RNG.uniform(-25, 25, 100_000), RNG.uniform(-1e-3, 1e-3, 100_000)]), math.tanh, 3),
    ("cbrt", np.exp(RNG.uniform(-700, 700, 200_000)) * RNG.choice([-1.0, 1.0], 200_000), math.cbrt, 3),
    ("sin", np.concatenate([RNG.uniform(-200, 200, 100_000), RNG.uniform(-1e5, 1e5, 100_000)]), math.sin, 2),
    ("cos", RNG.uniform(-200, 200, 200_000), math.cos, 1),
]


@pytest.mark.parametrize(("name", "x", "reference", "bound"), CASES, ids=[c[0] for c in CASES])
def test_within_a_few_ulp_of_the_c_library(name, x, reference, bound):
    got = getattr(portable, name)(x)
    want = np.array([reference(v) for v in x])
    assert ulps(got, want).max() <= bound
    # scalars go through the same C
    assert all(getattr(portable, name)(float(v)) == g for v, g in zip(x[:2000], got[:2000]))


def test_pow_on_the_laws_range():
    x, y = np.exp(RNG.uniform(-40, 40, 200_000)), RNG.uniform(0.0, 1.0, 200_000)
    assert ulps(portable.pow(x, y), x**y).max() <= 1
    x, y = np.exp(RNG.uniform(-700, 700, 100_000)), RNG.uniform(-1.0, 1.0, 100_000)
    assert ulps(portable.pow(x, y), x**y).max() <= 1


def test_special_values():
    inf, nan = math.inf, math.nan
    assert [portable.exp(v) for v in (0.0, inf, -inf, 710.0, -746.0)] == [1.0, inf, 0.0, inf, 0.0]
    assert math.isnan(portable.exp(nan)) and math.isnan(portable.log(-1.0)) and math.isnan(portable.pow(-2.0, 0.5))
    assert [portable.log(v) for v in (1.0, 0.0, inf)] == [0.0, -inf, inf]
    assert portable.log(5e-324) == math.log(5e-324)  # subnormal
    assert [portable.tanh(v) for v in (0.0, 30.0, -30.0)] == [0.0, 1.0, -1.0]
    assert math.copysign(1.0, portable.tanh(-0.0)) == -1.0
    assert [portable.cbrt(v) for v in (27.0, -8.0, 0.0, inf)] == [3.0, -2.0, 0.0, inf]
    assert [portable.pow(v, 0.5) for v in (0.0, 1.0, 4.0)] == [0.0, 1.0, 2.0]
    assert portable.pow(0.0, 0.0) == 1.0 and portable.pow(7.0, 0.0) == 1.0
    assert math.isnan(portable.sin(inf)) and portable.sin(0.0) == 0.0 and portable.cos(0.0) == 1.0
    assert portable.ipow(0.3, 0) == 1.0 and portable.ipow(0.3, 3) == 0.3 * 0.3 * 0.3


def test_noise_stream_is_gaussian_and_reproducible():
    a = portable.NoiseStream(42).draw(200_000, 1.0, 2.0)
    assert np.array_equal(a, portable.NoiseStream(42).draw(200_000, 1.0, 2.0))
    assert not np.array_equal(a[:10], portable.NoiseStream(43).draw(10, 1.0, 2.0))
    # mean 0, std 1 and 2 within 4 standard errors; no correlation between sensors
    assert np.all(np.abs(a.mean(axis=0)) < 4 * np.array([1.0, 2.0, 2.0]) / math.sqrt(a.shape[0]))
    assert np.all(np.abs(a.std(axis=0) / np.array([1.0, 2.0, 2.0]) - 1.0) < 4 / math.sqrt(2 * a.shape[0]))
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 4 / math.sqrt(a.shape[0])
    # chunks continue the stream; a pickled stream continues where it was
    s = portable.NoiseStream(42)
    first = s.draw(1000, 1.0, 2.0)
    t = pickle.loads(pickle.dumps(s))
    assert np.array_equal(np.vstack([first, t.draw(500, 1.0, 2.0)]), a[:1500])
    with pytest.raises(ValueError, match="seed"):
        portable.NoiseStream(-1)
