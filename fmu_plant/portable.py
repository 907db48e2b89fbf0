"""Elementary functions and sensor noise that give the same bits on every platform (docs/model.md §5.1).

The closed loops this project simulates are chaotic: a result that differs in its last bit grows
into another trajectory within seconds. A C library's ``exp``, ``pow``, ``tanh``, ``sin``, ... and
NumPy's vector kernels are each free to differ in that bit between CPUs (glibc's FMA variants,
NumPy's AVX2 and AVX-512 code paths). So every transcendental function a run's numbers go through
is the project's own, written with IEEE 754's correctly rounded operations only, in
``fmu_plant/c/portable_math.h``: the FMUs and the compiled controller compile it in, and this module
calls the same C (``fmu_plant/c/portable.c``, compiled once like the other small libraries), so
the Python side computes the very same bits. The sensor noise is one generator
(``fmu_plant/c/sensor_noise.h``: xoshiro256** seeded by splitmix64, Marsaglia's polar method),
used by the controller FMU and, through :class:`NoiseStream`, by the native run.

Scalars in, float out; arrays in (any shape), arrays out. ``pow`` takes ``x >= 0`` only: the laws
take ``|x|^p`` and the sign apart.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from .build import PACKAGE_DIR, native_library

SOURCE = PACKAGE_DIR / "c" / "portable.c"
_D = ctypes.c_double
_P = ctypes.POINTER(ctypes.c_double)
_N = ctypes.c_size_t
_UNARY = ("exp", "log", "tanh", "cbrt", "sin", "cos")


class _Library:
    """The compiled library, loaded (and compiled, once per checkout) on first use."""

    def __getattr__(self, name: str) -> Any:
        lib = ctypes.CDLL(str(native_library(SOURCE, "the portable math library")))
        for f in _UNARY:
            scalar, array = getattr(lib, f"pm_{f}_1"), getattr(lib, f"pm_{f}_n")
            scalar.restype, scalar.argtypes = _D, [_D]
            array.restype, array.argtypes = None, [_P, _P, _N]
        lib.pm_pow_1.restype, lib.pm_pow_1.argtypes = _D, [_D, _D]
        lib.pm_pow_n.restype, lib.pm_pow_n.argtypes = None, [_P, _P, _P, _N]
        lib.pm_ipow_1.restype, lib.pm_ipow_1.argtypes = _D, [_D, ctypes.c_int]
        lib.noise_stream_size.restype, lib.noise_stream_size.argtypes = _N, []
        lib.noise_stream_seed.restype, lib.noise_stream_seed.argtypes = None, [ctypes.c_void_p, ctypes.c_ulonglong]
        lib.noise_stream_fill.restype = None
        lib.noise_stream_fill.argtypes = [ctypes.c_void_p, _D, _D, _P, _N]
        names = [f"pm_{f}_{kind}" for f in _UNARY for kind in "1n"]
        names += ["pm_pow_1", "pm_pow_n", "pm_ipow_1", "noise_stream_size", "noise_stream_seed", "noise_stream_fill"]
        self.__dict__.update({n: getattr(lib, n) for n in names}, handle=lib)
        return self.__dict__[name]


C = _Library()


def _unary(name: str, x: Any) -> Any:
    if isinstance(x, float | int):
        return getattr(C, f"pm_{name}_1")(float(x))
    a = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(a)
    getattr(C, f"pm_{name}_n")(a.ctypes.data_as(_P), out.ctypes.data_as(_P), a.size)
    return out


def exp(x: Any) -> Any:
    """``e^x`` (within 1 ulp of glibc's on the models' ranges: tests/fmu/test_portable_math.py)."""
    return _unary("exp", x)


def log(x: Any) -> Any:
    """Natural logarithm."""
    return _unary("log", x)


def tanh(x: Any) -> Any:
    """Hyperbolic tangent."""
    return _unary("tanh", x)


def cbrt(x: Any) -> Any:
    """Cube root (odd: ``cbrt(-x) = -cbrt(x)``)."""
    return _unary("cbrt", x)


def sin(x: Any) -> Any:
    """Sine (radians; accurate for ``|x| < 1.6e6``, deterministic beyond)."""
    return _unary("sin", x)


def cos(x: Any) -> Any:
    """Cosine (as :func:`sin`)."""
    return _unary("cos", x)


def pow(x: Any, y: Any) -> Any:
    """``x^y`` for ``x >= 0`` (NaN for a negative ``x``)."""
    if isinstance(x, float | int) and isinstance(y, float | int):
        return C.pm_pow_1(float(x), float(y))
    a, b = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    out = np.empty(a.shape)
    C.pm_pow_n(a.ctypes.data_as(_P), b.ctypes.data_as(_P), out.ctypes.data_as(_P), a.size)
    return out


def ipow(x: float, n: int) -> float:
    """``x^n`` for a whole ``n >= 0`` as ``x*x*...*x`` (left to right), exact where the products are."""
    p = 1.0
    for i in range(n):
        p = x if i == 0 else p * x
    return p


class NoiseStream:
    """The sensor noise generator of ``sensor_noise.h``, started at ``seed`` (an integer >= 0).

    :meth:`draw` gives the next ``n`` samples' noise as an array of shape ``(n, 3)``: the columns
    ``y``, ``p_P``, ``p_N``, each times its sensor's standard deviation, drawn sample by sample in
    that order, as ``SlidingModeController.fmu`` draws them. A stream pickles with its state.
    """

    def __init__(self, seed: int) -> None:
        if not 0 <= int(seed) < 2**64:
            raise ValueError(f"the noise seed must be an integer in [0, 2^64), got {seed!r}")
        self.seed = int(seed)
        self._state = ctypes.create_string_buffer(C.noise_stream_size())
        C.noise_stream_seed(self._state, self.seed)

    def draw(self, n: int, y_std: float, p_std: float) -> np.ndarray:
        out = np.empty((int(n), 3))
        C.noise_stream_fill(self._state, float(y_std), float(p_std), out.ctypes.data_as(_P), int(n))
        return out

    def __getstate__(self) -> dict[str, Any]:
        return {"seed": self.seed, "state": self._state.raw}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.seed = state["seed"]
        self._state = ctypes.create_string_buffer(state["state"], len(state["state"]))
