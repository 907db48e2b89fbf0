"""Bit-for-bit comparison of float arrays, shared by the compiled-controller and fast-path tests."""

from __future__ import annotations

import numpy as np


def same_bits(a: np.ndarray, b: np.ndarray, name: str = "") -> None:
    """Equal bit for bit (so +0.0 and -0.0 differ), NaN where NaN (a NaN's sign bit is not
    reproducible, not even by Python from one call to the next)."""
    assert a.shape == b.shape, name
    nan = np.isnan(a)
    np.testing.assert_array_equal(nan, np.isnan(b), err_msg=name)
    np.testing.assert_array_equal(a[~nan].view(np.uint64), b[~nan].view(np.uint64), err_msg=name)
