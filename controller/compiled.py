"""The compiled twin of :class:`~controller.sliding.SlidingModeController` (``c/sliding_mode.c``).

The co-simulation master's C kernel can call a controller without going through Python at every
sample. :meth:`SlidingModeController.native` returns a :class:`NativeSlidingMode` that holds the
controller's constants and state in a C struct; its ``function`` is the address of
``smc_step(state, t, measured, reference, out)``, which computes exactly what
:meth:`SlidingModeController.step` computes, operation for operation, so the results are
bit-identical (``tests/controller/test_controller_native.py``).

What the twin takes from the Python objects, at the moment it is made: every constant (gains,
bands, the nominal model's coefficients, the differentiator's or the linear filter's coefficients)
and the state (the continuous exponent ``alpha``, the differentiator's or filter's states, the
command held by ``delay_samples = 1``). The sensor noise stays
Python's: :meth:`NativeSlidingMode.begin_chunk` draws the next samples from the controller's own
:class:`~controller.sensing.Sensing` generators, the same numbers in the same order.
:meth:`NativeSlidingMode.write_back` copies the C state back, so that after a run the Python
controller is where the Python loop would have left it (except for the noise streams after a run
stopped midway: they are at the end of the chunk drawn).

Only the built-in pieces have a twin: a subclass that overrides ``step``, a policy or sensing
chain of another class gets ``None`` from :meth:`~SlidingModeController.native`, and the master
then calls ``step`` from Python.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, c_double, c_int, c_size_t, c_void_p
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .laws import Continuous, Linear, Switching, Twisting
from .sensing import LevantDifferentiator, Sensing, StateVariableFilter

if TYPE_CHECKING:
    from .sliding import SlidingModeController

SOURCE = Path(__file__).resolve().parent / "c" / "sliding_mode.c"

#: ``smc_state.policy`` for each policy class (the enum of ``sliding_mode.c``).
POLICY_CODES = {Twisting: 0, Linear: 1, Switching: 2, Continuous: 3}
#: ``smc_state.mode`` for each sensing mode, and the estimator class each has a twin of.
MODE_CODES = {"ideal": 0, "differentiator": 1, "linear": 2}
ESTIMATORS = {"ideal": type(None), "differentiator": LevantDifferentiator, "linear": StateVariableFilter}
#: ``MAX_LEVELS`` of ``sliding_mode.c``: the differentiator's levels at most (order 3, filtering 2).
MAX_LEVELS = 6


class _State(ctypes.Structure):
    """``smc_state`` of ``sliding_mode.c``, field for field."""

    _fields_ = [
        ("policy", c_int),
        ("k1", c_double), ("k2", c_double), ("lam", c_double), ("u_max", c_double),
        ("eps_s", c_double), ("eps_sd", c_double), ("k_alpha", c_double), ("Ts_alpha", c_double),
        ("alpha", c_double),
        ("phi", c_double * 6), ("plus", c_double * 6), ("minus", c_double * 6),
        ("V0", c_double), ("S", c_double), ("c_v", c_double), ("c_f", c_double), ("b_v", c_double),
        ("mode", c_int),
        ("n_levels", c_int), ("n_filter", c_int),
        ("coefficient", c_double * MAX_LEVELS), ("exponent", c_double * MAX_LEVELS),
        ("power", c_int * MAX_LEVELS), ("taylor", c_double * MAX_LEVELS),
        ("svf", c_double * 3),
        ("Ts", c_double), ("half_Ts2", c_double),
        ("s", c_double * MAX_LEVELS),
        ("started", c_int),
        ("corrupts", c_int),
        ("noise_y", POINTER(c_double)), ("noise_pP", POINTER(c_double)), ("noise_pN", POINTER(c_double)),
        ("i_noise", c_size_t), ("n_noise", c_size_t),
        ("y_quant", c_double), ("p_quant", c_double),
        ("delay", c_int), ("u_held", c_double),
    ]  # fmt: skip


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """Compile (once, cached by the source's hash, under ``native/`` of the build root) and load."""
    from fmu_plant.build import native_library

    lib = ctypes.CDLL(str(native_library(SOURCE, "the controller's compiled twin")))
    lib.smc_steps.argtypes = (c_void_p, c_size_t, POINTER(c_double), POINTER(c_double), POINTER(c_double))
    lib.smc_steps.restype = c_int
    return lib


def supports(controller: SlidingModeController) -> bool:
    """Whether ``controller`` is made only of pieces the twin reproduces."""
    from .sliding import SlidingModeController

    sensing = controller.sensing
    return (
        type(controller).step is SlidingModeController.step
        and type(controller.policy) in POLICY_CODES
        and type(sensing) is Sensing
        and sensing.mode in MODE_CODES
        and type(sensing.differentiator) is ESTIMATORS[sensing.mode]
    )


class NativeSlidingMode:
    """The C state of one controller and the address of its step function.

    ``function(state, t, measured, reference, out)`` with ``measured`` the bench's true
    ``(y, v, a, p_P, p_N)``, ``reference`` ``(y_ref, dy_ref, ddy_ref, dddy_ref)`` and ``out``
    receiving ``(u, sigma, sigma_dot, alpha, v_hat, a_hat)`` (the fields of
    :class:`~controller.base.ControlOutput`).
    """

    def __init__(self, controller: SlidingModeController) -> None:
        if not supports(controller):
            raise ValueError(f"{type(controller).__name__} has pieces the compiled controller does not reproduce")
        self._lib = library()
        self.controller = controller
        policy, sensing = controller.policy, controller.sensing
        (*coefficients, V0, S, c_v, c_f, b_v, lam, k1, k2, u_max) = controller._const
        st = _State()
        st.policy = POLICY_CODES[type(policy)]
        st.k1, st.k2, st.lam, st.u_max = k1, k2, lam, u_max
        st.eps_s = getattr(policy, "eps_s", 0.0)
        st.eps_sd = getattr(policy, "eps_sd", 0.0)
        if isinstance(policy, Continuous):
            st.k_alpha, st.Ts_alpha, st.alpha = policy.k_alpha, policy.Ts, policy.alpha
        st.phi[:], st.plus[:], st.minus[:] = coefficients[0:6], coefficients[6:12], coefficients[12:18]
        st.V0, st.S, st.c_v, st.c_f, st.b_v = V0, S, c_v, c_f, b_v
        st.mode = MODE_CODES[sensing.mode]
        d = sensing.differentiator
        if isinstance(d, LevantDifferentiator):
            n = len(d.state)
            st.n_levels, st.n_filter = n, d.filter
            st.coefficient[:n], st.exponent[:n], st.power[:n] = d.coefficients, d.exponents, d.powers
            st.taylor[: len(d.taylor_terms)] = d.taylor_terms
            st.Ts = d.Ts
        elif isinstance(d, StateVariableFilter):
            st.svf[:] = d.coefficients
            st.Ts, st.half_Ts2 = d.Ts, d.half_Ts2
        if d is not None:
            st.s[: len(d.state)] = d.state
            st.started = int(d._started)
        st.delay, st.u_held = controller.delay_samples, controller._u_held
        st.corrupts = int(sensing._corrupts)
        st.y_quant, st.p_quant = sensing.y_quant, sensing.p_quant
        self._state = st
        self._noise = np.zeros((3, 0))
        self._point_noise()
        #: ``void *`` of the state and ``int (*)(void *, double, const double *, const double *,
        #: double *)`` of ``smc_step``, for a C caller.
        self.state = ctypes.addressof(st)
        self.function = ctypes.cast(self._lib.smc_step, c_void_p).value

    def _point_noise(self) -> None:
        st = self._state
        st.noise_y, st.noise_pP, st.noise_pN = (row.ctypes.data_as(POINTER(c_double)) for row in self._noise)
        st.i_noise = 0
        st.n_noise = self._noise.shape[1] if st.corrupts else 0

    def begin_chunk(self, n: int) -> None:
        """Before the next ``n`` samples: draw their sensor noise from the controller's generators."""
        if self._state.corrupts:
            self._noise = np.ascontiguousarray(self.controller.sensing.next_noise(n))
            self._point_noise()

    def steps(self, measured: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Run the law on ``n`` samples (``measured`` n x 5, ``reference`` n x 4); returns n x 6.

        For tests and the benchmark; draws the noise of the ``n`` samples itself."""
        measured = np.ascontiguousarray(measured, dtype=float)
        reference = np.ascontiguousarray(reference, dtype=float)
        n = measured.shape[0]
        if measured.shape != (n, 5) or reference.shape != (n, 4):
            raise ValueError(f"measured must be n x 5 and reference n x 4, got {measured.shape}, {reference.shape}")
        out = np.empty((n, 6))
        self.begin_chunk(n)
        ptr = POINTER(c_double)
        status = self._lib.smc_steps(self.state, n, measured.ctypes.data_as(ptr), reference.ctypes.data_as(ptr),
                                     out.ctypes.data_as(ptr))
        if status:
            raise RuntimeError(f"the compiled controller stopped with status {status}")
        return out

    def write_back(self) -> None:
        """Copy the C state (continuous ``alpha``, differentiator or filter, held command) into the
        Python controller.

        The noise streams are where :meth:`begin_chunk` left them: at the end of the last chunk
        drawn (after a run stopped midway, past the samples actually used)."""
        st = self._state
        policy, d = self.controller.policy, self.controller.sensing.differentiator
        if isinstance(policy, Continuous):
            policy.alpha = st.alpha
        if d is not None:
            d.state[:] = st.s[: len(d.state)]
            d._started = bool(st.started)
        self.controller._u_held = st.u_held
