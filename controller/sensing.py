"""The controller's sensing chain (docs/model.md §4 and §9, docs/model.md §2.2's sensor ranges).

What the bench gives at each sample (its true ``y, v, a, p_P, p_N``) becomes what the law uses:

1. optional sensor noise (Gaussian, standard deviation ``y_noise`` in m, ``p_noise`` in Pa) and
   quantisation (steps ``y_quant`` in m, ``p_quant`` in Pa: ``q*floor(x/q + 1/2)``) on the measured
   ``y``, ``p_P``, ``p_N``; the noise comes from the one generator of the project
   (:class:`fmu_plant.portable.NoiseStream`, the controller FMU's too) seeded with the scenario's
   seed: at each sample ``y``, ``p_P``, ``p_N`` draw in turn, so a run and its SSP export see the
   same noise; drawn in blocks of :data:`NOISE_BLOCK` samples for speed;
2. the velocity and acceleration estimates ``v_hat``, ``a_hat``:

   * ``mode = "ideal"``: the bench's own ``v`` and ``a``;
   * ``mode = "differentiator"``: Levant's robust exact differentiator of order 2 or 3, with an
     optional filtering order 0..2, on the measured ``y`` (:class:`LevantDifferentiator`);
   * ``mode = "linear"``: the third-order state-variable filter ``Y(s)/(s/w_f + 1)^3`` on the
     measured ``y`` (:class:`StateVariableFilter`).

:meth:`Sensing.measure` returns ``(y, v_hat, a_hat, p_P, p_N)``, in the order of
:class:`controller.base.Measurement` (the ideal noise-free chain returns the measurement itself).
``y`` is the measured position, except with the linear filter, whose three states ``y_f``,
``y_f'``, ``y_f''`` stand for ``y``, ``v_hat``, ``a_hat`` together (docs/model.md §9).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from fmu_plant import portable

from . import constants, settings
from .base import Measurement
from .constants import LEVANT_LAMBDAS, POWER_CBRT2, POWER_POW, POWER_SIGN, POWER_SQRT
from .settings import DIFFERENTIATOR_ORDERS, FILTER_ORDERS, SENSING_MODES

__all__ = ["DIFFERENTIATOR_ORDERS", "FILTER_ORDERS", "LEVANT_LAMBDAS", "NOISE_BLOCK", "POWER_CBRT2", "POWER_POW",
           "POWER_SIGN", "POWER_SQRT", "SENSING_MODES", "LevantDifferentiator", "Sensing", "StateVariableFilter",
           "quantise"]

#: Noise samples drawn per call of the generator (one block lasts 0.8 s at Ts = 0.2 ms).
NOISE_BLOCK = 4096


class LevantDifferentiator:
    """Levant's robust exact (filtering) differentiator, explicit Euler at ``Ts`` with the
    Livne-Levant Taylor terms (docs/model.md §4 and §9).

    ``order`` ``n_d`` (2 or 3) derivatives of ``y`` are estimated, with ``L`` a bound of
    ``|y^(n_d+1)|`` (m/s^3 for order 2, m/s^4 for order 3); ``filter`` ``n_f`` (0..2) is the
    filtering order. The differentiator has ``n = n_d + n_f`` levels after the first and Levant's
    recursive coefficients ``lambda_n .. lambda_0`` (:data:`LEVANT_LAMBDAS`: 2, 1.5, 1.1 for
    ``n = 2``; 3, 2, 1.5, 1.1 for ``n = 3``; 5, 3, 2, 1.5, 1.1; 7, 5, 3, 2, 1.5, 1.1)::

        xi_j' = v_j = -lambda_{n-j} * L^(1/(n+1-j)) * |e_j|^((n-j)/(n+1-j)) * sign(e_j) + xi_{j+1}
        e_j   = xi_j - v_{j-1}      (j = 1 .. n)
        xi_n' = -lambda_0 * L * sign(e_n)

    Without filtering (``n_f = 0``) ``xi_j = z_j``, the estimate of ``y^(j)``, and ``e_0 = z_0 - y``:
    for ``n_d = 2`` these are the three lines of docs/model.md §4, for ``n_d = 3`` the four of
    §9. With filtering (Levant and Livne, "Robust exact filtering differentiators", European
    Journal of Control 55, 2020), the ``n``-th order differentiator runs on the ``n_f``-fold
    integral ``I`` of ``y``: its first ``n_f`` levels estimate ``I, I', ...`` and are kept as their
    errors ``w_j = xi_{j-1} - I^(j-1)`` (``j = 1 .. n_f``, zero at the start), the rest is
    ``z_i = xi_{n_f+i}``, the estimate of ``y^(i)``. Then ``e_0 = w_1`` and ``y`` enters once::

        w_j'     = w_{j+1} - mu_{j-1}           (j < n_f)
        w_{n_f}' = z_0 - mu_{n_f-1} - y         (computed as v_{n_f-1} - y)

    with ``mu_j = lambda_{n-j} L^(1/(n+1-j)) |e_j|^((n-j)/(n+1-j)) sign(e_j)`` the correction of
    level ``j`` (so ``e_{j+1} = mu_j``, the same recursion). Written out with every correction as a
    power of ``w_1`` this is the paper's non-recursive filtering differentiator (docs/model.md §9):
    the filtering levels add integrators in front of the differentiator, which average out a noise
    of small integral before it is differentiated; for bounded noise of amplitude ``eps`` the
    accuracy stays ``|z_i - y^(i)| ~ L^(i/(n_d+1)) eps^((n_d+1-i)/(n_d+1))``.

    Discrete form: explicit Euler at ``Ts`` with ``y = y(t_k)`` in the right-hand sides, plus the
    Taylor terms of Livne and Levant ("Proper discretization of homogeneous differentiators",
    Automatica 2014) on the ``z`` levels, the filter levels being plain Euler::

        z_i(t_{k+1}) = z_i + Ts*v_{n_f+i} + sum_{m=2..n_d-i} Ts^m/m! * z_{i+m}     (i < n_d)
        z_{n_d}(t_{k+1}) = z_{n_d} - Ts*lambda_0*L*sign(e_n)

    (for ``n_d = 2``: ``z_0 + Ts*v_0 + Ts^2/2*z_2``, ``z_1 + Ts*v_1``). The Taylor terms keep the
    discrete differentiator's asymptotic accuracy ``|z_i - y^(i)| <= C_i * L * Ts^(n_d+1-i)``:
    without them (``taylor=False``, the plain Euler form) the velocity error is only of order
    ``Ts``, a lag of about ``Ts*y''/2`` (1e-4 m/s per m/s^2 of acceleration at 0.2 ms).

    :meth:`update` called with ``y(t_k)`` returns ``(z_0, ..., z_{n_d})(t_k)``, the estimates of
    ``(y, y', ...)`` *at* ``t_k`` (computed from the samples before ``t_k``), then advances the
    state to ``t_{k+1}``. The first call initialises ``z_0 = y(t_0)``, every other state 0 (a
    carriage at rest, the state every scenario starts from) and returns those.
    """

    def __init__(self, L: float, Ts: float, taylor: bool = True, order: int = 2, filter: int = 0) -> None:
        settings.check(L=L, Ts=Ts, order=order, filter=filter)
        self.L = float(L)
        self.Ts = float(Ts)
        self.order = int(order)
        self.filter = int(filter)
        self.taylor = bool(taylor)
        #: what :func:`controller.constants.levant` computes: the compiled twin's constants
        self.constants = constants.levant(self.L, self.Ts, self.order, self.filter, self.taylor)
        #: per level j = 0 .. n: coefficient lambda_{n-j}*L^(1/(n+1-j)), exponent (n-j)/(n+1-j)
        #: and how the power is computed (the last level's is a sign)
        self.coefficients = self.constants["coefficient"]
        self.exponents = self.constants["exponent"]
        self.powers = self.constants["power"]
        #: Ts^m/m! for m = 0 .. n_d (the Taylor terms; 0 with taylor=False; m < 2 unused)
        self.taylor_terms = self.constants["taylor"]
        self.update = _unrolled_update(self).__get__(self)
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next :meth:`update` initialises the state from its ``y``."""
        self.state = [0.0] * (self.order + self.filter + 1)
        self._started = False

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["update"]  # made from the configuration, not pickled (its code has no module)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.update = _unrolled_update(self).__get__(self)

    def update(self, y: float) -> tuple[float, ...]:  # replaced per instance in __init__
        """Estimates ``(y, y', ..., y^(n_d))`` at the sample of ``y``; advances the state by ``Ts``."""
        raise NotImplementedError  # pragma: no cover


def _unrolled_update(d: LevantDifferentiator) -> Any:
    """The update of ``d``'s recursion written out level by level, as the Python of one sample.

    A loop over the levels costs about three times the straight-line code of the second-order
    differentiator; the recursion is therefore unrolled once per configuration into a function
    whose operations, in their order, are those of ``controller/c/sliding_mode.c`` (which loops):
    the compiled twin's bit-identity tests check the two against each other for every order and
    filtering order.
    """
    n_f, n = d.filter, d.order + d.filter
    s = [f"s{j}" for j in range(n + 1)]
    lines = [
        "def update(self, y):",
        "    state = self.state",
        "    if not self._started:",
        f"        state[{n_f}] = y",
        "        self._started = True",
        f"    {', '.join(s)}, = state",
        f"    e = {s[0]}" if n_f else f"    e = {s[0]} - y",
    ]
    for j in range(n):
        c, p = f"c{j}", f"p{j}"
        if d.powers[j] == POWER_CBRT2:
            mu = f"{c} * cbrt(e * e) if e > 0.0 else -{c} * cbrt(e * e)"
        elif d.powers[j] == POWER_SQRT:
            mu = f"{c} * sqrt(e) if e > 0.0 else -{c} * sqrt(-e)"
        else:
            mu = f"{c} * pow(e, {p}) if e > 0.0 else -{c} * pow(-e, {p})"
        lines += [f"    mu = {mu}", f"    v{j} = {s[j + 1]} - mu", f"    e = {s[j + 1]} - v{j}"]
    lines.append(f"    d = -c{n} if e > 0.0 else (c{n} if e < 0.0 else 0.0)")
    for j in range(n):
        if j < n_f - 1:
            rhs = f"{s[j]} + Ts * v{j}"
        elif j == n_f - 1:
            rhs = f"{s[j]} + Ts * (v{j} - y)"
        else:
            rhs = " + ".join([f"{s[j]}", f"Ts * v{j}", *[f"t{m} * {s[j + m]}" for m in range(2, n + 1 - j)]])
        lines.append(f"    state[{j}] = {rhs}")
    lines += [f"    state[{n}] = {s[n]} + Ts * d", f"    return {', '.join(s[n_f:])},"]
    namespace: dict[str, Any] = {"cbrt": portable.cbrt, "sqrt": math.sqrt, "pow": portable.pow, "Ts": d.Ts}
    namespace |= {f"c{j}": c for j, c in enumerate(d.coefficients)}
    namespace |= {f"p{j}": p for j, p in enumerate(d.exponents)}
    namespace |= {f"t{m}": t for m, t in enumerate(d.taylor_terms)}
    exec(_compiled("\n".join(lines)), namespace)
    return namespace["update"]


@functools.lru_cache(maxsize=64)
def _compiled(source: str) -> Any:
    """The code of an unrolled update, compiled once per process: the source holds only names and
    integers (the configuration's numbers come in the namespace), so one code serves every
    differentiator of that order and filtering order (compiling it cost a run about 1 ms)."""
    return compile(source, "<unrolled Levant update>", "exec")


class StateVariableFilter:
    """The linear state-variable filter ``Y_f(s) = Y(s)/(s/w_f + 1)^3`` (docs/model.md §9).

    Its states are the filtered position and its first two derivatives, ``x = (y_f, y_f', y_f'')``::

        x1' = x2,   x2' = x3,   x3' = w_f^3*(y - x1) - 3*w_f^2*x2 - 3*w_f*x3

    discretised as the differentiator is (explicit Euler at ``Ts`` with the Taylor terms)::

        x1 <- x1 + Ts*x2 + Ts^2/2*x3,   x2 <- x2 + Ts*x3,   x3 <- x3 + Ts*x3'

    For an input polynomial of degree <= 2 the continuous filter's polynomial steady state is an
    exact solution of this scheme (the Taylor terms integrate it without error), so the discrete
    filter converges to it: a ramp's velocity and a parabola's acceleration come out exactly, and
    the filter's lag is the continuous one, ``3/w_f`` (``x2 = y' - 3*y''/w_f`` on a parabola). The
    scheme is stable for ``w_f*Ts <= 1`` (spectral radius 0.92 there; it grows past 1 near 1.2).

    :meth:`update` returns ``(x1, x2, x3)`` at the sample, then advances; the first call
    initialises ``x1 = y(t_0)``, ``x2 = x3 = 0``.
    """

    def __init__(self, w_f: float, Ts: float) -> None:
        settings.check(Ts=Ts, w_f=w_f)
        if problem := settings.filter_violation(w_f, Ts):
            raise ValueError(f"w_f {problem}, got {w_f!r}")
        self.w_f = float(w_f)
        self.Ts = float(Ts)
        #: what :func:`controller.constants.state_variable_filter` computes: the twin's constants
        self.constants = constants.state_variable_filter(self.w_f, self.Ts)
        self.half_Ts2 = self.constants["half_Ts2"]
        #: the characteristic polynomial's coefficients w_f^3, 3*w_f^2, 3*w_f
        self.coefficients = self.constants["svf"]
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next :meth:`update` initialises the state from its ``y``."""
        self.state = [0.0, 0.0, 0.0]
        self._started = False

    def update(self, y: float) -> tuple[float, float, float]:
        """``(y_f, y_f', y_f'')`` at the sample of ``y``; advances the state by one ``Ts``."""
        s = self.state
        if not self._started:
            s[0], s[1], s[2] = y, 0.0, 0.0
            self._started = True
        x1, x2, x3 = s
        c3, c2, c1 = self.coefficients
        Ts = self.Ts
        s[0] = x1 + Ts * x2 + self.half_Ts2 * x3
        s[1] = x2 + Ts * x3
        s[2] = x3 + Ts * (c3 * (y - x1) - c2 * x2 - c1 * x3)
        return x1, x2, x3


def quantise(x: float, q: float) -> float:
    """``q*floor(x/q + 1/2)``: round to the nearest multiple of ``q`` (half-way rounds up).

    A non-finite ``x`` passes unchanged, and so does an ``x/q`` that overflows (``floor`` would
    raise), as ``q*(x/q + 1/2)``: a broken measurement reaches the bench, which refuses it.
    """
    if not math.isfinite(x):
        return x
    r = x / q + 0.5
    if not math.isfinite(r):
        return q * r
    return q * math.floor(r)


class Sensing:
    """The sensing chain: noise and quantisation, then ideal, differentiated or filtered derivatives.

    Parameters
    ----------
    mode
        ``"ideal"`` (the bench's ``v``, ``a``), ``"differentiator"`` (Levant on ``y``) or
        ``"linear"`` (the state-variable filter on ``y``).
    Ts
        sampling period (s), the estimators' Euler step.
    L
        differentiator parameter, a bound of ``|y^(order+1)|`` (m/s^3 for order 2, m/s^4 for
        order 3), default 1e3 (docs/model.md §4).
    order, filter
        the differentiator's order (2: ``v_hat``, ``a_hat``; 3: also ``y^(3)``) and filtering
        order (0..2), docs/model.md §9.
    w_f
        the linear filter's corner (rad/s), default 1000.
    y_noise, y_quant, p_noise, p_quant
        position noise std (m) and quantisation step (m), pressure noise std (Pa) and step (Pa);
        0 disables each.
    seed
        seed of the noise generators (the scenario's seed).
    """

    def __init__(
        self,
        mode: str = "differentiator",
        *,
        Ts: float = 2e-4,
        L: float = 1e3,
        order: int = 2,
        filter: int = 0,
        w_f: float = 1000.0,
        y_noise: float = 0.0,
        y_quant: float = 0.0,
        p_noise: float = 0.0,
        p_quant: float = 0.0,
        seed: int = 0,
    ) -> None:
        settings.check(mode=mode, y_noise=y_noise, y_quant=y_quant, p_noise=p_noise, p_quant=p_quant)
        self.mode = mode
        self.Ts = float(Ts)
        self.L = float(L)
        self.order = int(order)
        self.filter = int(filter)
        self.w_f = float(w_f)
        self.y_noise = float(y_noise)
        self.y_quant = float(y_quant)
        self.p_noise = float(p_noise)
        self.p_quant = float(p_quant)
        self.seed = int(seed)
        self.differentiator: LevantDifferentiator | StateVariableFilter | None = None
        if mode == "differentiator":
            self.differentiator = LevantDifferentiator(self.L, self.Ts, order=self.order, filter=self.filter)
        elif mode == "linear":
            self.differentiator = StateVariableFilter(self.w_f, self.Ts)
        corruption = constants.sensor_corruption(self.y_noise, self.y_quant, self.p_noise, self.p_quant)
        self._corrupts = corruption["corrupts"]
        #: ``smc_state``'s constants of this chain (:mod:`controller.constants`), for the compiled twin
        self.constants = {"mode": SENSING_MODES.index(mode), **corruption,
                          **(self.differentiator.constants if self.differentiator is not None else {})}
        self.reset()
        # The per-sample path is chosen once, so that measure() has no branch on the configuration.
        if self.differentiator is not None:
            self._differentiate = self.differentiator.update
        if mode == "ideal":
            self.measure = self._measure_ideal if self._corrupts else self._measure_ideal_exact
        elif mode == "linear":
            self.measure = self._measure_filtered if self._corrupts else self._measure_filtered_exact
        else:
            self.measure = (
                self._measure_differentiated if self._corrupts else self._measure_differentiated_exact
            )

    def reset(self) -> None:
        """Restart the noise streams from the seed and the differentiator from its next sample."""
        self._stream = portable.NoiseStream(self.seed)
        self._i = NOISE_BLOCK  # the first corrupt() draws the first block
        if self.differentiator is not None:
            self.differentiator.reset()

    def _draw_blocks(self) -> None:
        """The next :data:`NOISE_BLOCK` noise samples of each sensor, already scaled by its std."""
        block = self._stream.draw(NOISE_BLOCK, self.y_noise, self.p_noise)
        self._y_block, self._pP_block, self._pN_block = (block[:, i].tolist() for i in range(3))
        self._i = 0

    def next_noise(self, n: int) -> np.ndarray:
        """The noise of the next ``n`` samples, rows ``(y, p_P, p_N)`` (shape ``(3, n)``), taken
        from the same blocks as :meth:`corrupt` takes them, which then continues after them (the
        compiled controller, :mod:`controller.compiled`, adds them in C)."""
        out = np.empty((3, n))
        j = 0
        while j < n:
            if self._i >= NOISE_BLOCK:
                self._draw_blocks()
            take = min(n - j, NOISE_BLOCK - self._i)
            for row, block in enumerate((self._y_block, self._pP_block, self._pN_block)):
                out[row, j : j + take] = block[self._i : self._i + take]
            self._i += take
            j += take
        return out

    def measure(self, m: Measurement) -> Any:  # replaced per instance in __init__
        """``(y, v_hat, a_hat, p_P, p_N)`` from the bench's true outputs at this sample."""
        raise NotImplementedError  # pragma: no cover

    def corrupt(self, m: Measurement) -> tuple[float, float, float]:
        """The measured ``(y, p_P, p_N)``: true values plus noise, then quantised."""
        if self._i >= NOISE_BLOCK:
            self._draw_blocks()
        i = self._i
        self._i = i + 1
        y = m.y + self._y_block[i]
        p_P = m.p_P + self._pP_block[i]
        p_N = m.p_N + self._pN_block[i]
        if self.y_quant:
            y = quantise(y, self.y_quant)
        q = self.p_quant
        if q:
            p_P = quantise(p_P, q)
            p_N = quantise(p_N, q)
        return y, p_P, p_N

    def _measure_ideal_exact(self, m: Measurement) -> Measurement:
        return m

    def _measure_ideal(self, m: Measurement) -> tuple[float, float, float, float, float]:
        y, p_P, p_N = self.corrupt(m)
        return y, m.v, m.a, p_P, p_N

    def _measure_differentiated_exact(self, m: Measurement) -> tuple[float, float, float, float, float]:
        y = m.y
        z = self._differentiate(y)
        return y, z[1], z[2], m.p_P, m.p_N

    def _measure_differentiated(self, m: Measurement) -> tuple[float, float, float, float, float]:
        y, p_P, p_N = self.corrupt(m)
        z = self._differentiate(y)
        return y, z[1], z[2], p_P, p_N

    def _measure_filtered_exact(self, m: Measurement) -> tuple[float, float, float, float, float]:
        y_f, v_hat, a_hat = self._differentiate(m.y)
        return y_f, v_hat, a_hat, m.p_P, m.p_N

    def _measure_filtered(self, m: Measurement) -> tuple[float, float, float, float, float]:
        y, p_P, p_N = self.corrupt(m)
        y_f, v_hat, a_hat = self._differentiate(y)
        return y_f, v_hat, a_hat, p_P, p_N
