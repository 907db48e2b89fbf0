"""The paper's Theorem 1 made checkable: conditions (11)-(12), the vicinity (13), and estimates
of the bounds ``a_M``, ``b_m``, ``b_M`` of eq. (7) along a recorded run (docs/model.md §4).

Eq. (6): under the law (5), ``sigma'' = a(x, t) + b(x, t)*omega`` with::

    b = Phi_true(x, sign u_eff) / Phi_nom(x, s)        a = sigma''_true - b*omega

Theorem 1 (paper [12]): if ::

    k1 > k2 > 0,   (k1 - k2)*b_m > a_M,   (k1 + k2)*b_m - a_M > (k1 - k2)*b_M + a_M     (11)
    k1*eps_s + k2*eps_sd < k1 - k2                                                     (12)

then ``(sigma, sigma_dot)`` reaches in finite time the vicinity ::

    |sigma| < eps_sd^2 / (2*K_M^min) + eps_s,   |sigma_dot| < sqrt(eps_sd^2 + 2*K_m^max*eps_s)   (13)

with ``K_m^max = b_M*(k1 - k2) + a_M`` and ``K_M^min = b_m*(k1 + k2) - a_M``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fmu_plant import physics

from .nominal import NominalModel, nominal_model


@dataclass(frozen=True)
class TheoremCheck:
    """Which hypotheses of Theorem 1 hold for given gains and bounds, and the vicinity (13)."""

    k1: float
    k2: float
    eps_s: float
    eps_sd: float
    a_M: float
    b_m: float
    b_M: float
    gains_ordered: bool  #: (11a) k1 > k2 > 0
    twisting_dominates: bool  #: (11b) (k1 - k2)*b_m > a_M
    twisting_converges: bool  #: (11c) (k1 + k2)*b_m - a_M > (k1 - k2)*b_M + a_M
    condition_12: bool  #: k1*eps_s + k2*eps_sd < k1 - k2
    K_m_max: float  #: b_M*(k1 - k2) + a_M
    K_M_min: float  #: b_m*(k1 + k2) - a_M
    sigma_bound: float  #: eq. (13), inf when K_M_min <= 0
    sigma_dot_bound: float  #: eq. (13)

    @property
    def condition_11(self) -> bool:
        """All three inequalities of (11)."""
        return self.gains_ordered and self.twisting_dominates and self.twisting_converges

    @property
    def holds(self) -> bool:
        """(11) and (12): the theorem applies and the vicinity (13) is guaranteed."""
        return self.condition_11 and self.condition_12

    def summary(self) -> str:
        """A few readable lines: each condition and the vicinity."""

        def mark(ok: bool) -> str:
            return "holds" if ok else "FAILS"

        lhs_c = (self.k1 + self.k2) * self.b_m - self.a_M
        rhs_c = (self.k1 - self.k2) * self.b_M + self.a_M

        return "\n".join(
            [
                f"bounds a_M = {self.a_M:.6g}, b in [{self.b_m:.6g}, {self.b_M:.6g}]; "
                f"k1 = {self.k1:g}, k2 = {self.k2:g}, eps_s = {self.eps_s:g}, eps_sd = {self.eps_sd:g}",
                f"(11a) k1 > k2 > 0: {mark(self.gains_ordered)}",
                f"(11b) (k1-k2)*b_m > a_M: {(self.k1 - self.k2) * self.b_m:.6g} > {self.a_M:.6g}: "
                f"{mark(self.twisting_dominates)}",
                f"(11c) (k1+k2)*b_m - a_M > (k1-k2)*b_M + a_M: {lhs_c:.6g} > {rhs_c:.6g}: "
                f"{mark(self.twisting_converges)}",
                f"(12) k1*eps_s + k2*eps_sd < k1 - k2: {self.k1 * self.eps_s + self.k2 * self.eps_sd:.6g} < "
                f"{self.k1 - self.k2:.6g}: {mark(self.condition_12)}",
                f"(13) |sigma| < {self.sigma_bound:.6g} m/s, |sigma_dot| < {self.sigma_dot_bound:.6g} m/s^2 "
                f"(K_M^min = {self.K_M_min:.6g}, K_m^max = {self.K_m_max:.6g})",
            ]
        )


def check_conditions(
    k1: float, k2: float, eps_s: float, eps_sd: float, a_M: float, b_m: float, b_M: float
) -> TheoremCheck:
    """Conditions (11) and (12) of Theorem 1 and the vicinity (13) for gains and bounds of eq. (7).

    Raises :class:`ValueError` for bounds that cannot be bounds (``a_M < 0``, ``b_m > b_M``, NaN).
    """
    values = (k1, k2, eps_s, eps_sd, a_M, b_m, b_M)
    if not all(math.isfinite(float(x)) for x in values):
        raise ValueError(f"check_conditions needs finite numbers, got {values!r}")
    if a_M < 0.0:
        raise ValueError(f"a_M bounds |a| and must be >= 0, got {a_M!r}")
    if b_m > b_M:
        raise ValueError(f"b_m = {b_m!r} exceeds b_M = {b_M!r}")
    K_m_max = b_M * (k1 - k2) + a_M
    K_M_min = b_m * (k1 + k2) - a_M
    sigma_bound = eps_sd**2 / (2.0 * K_M_min) + eps_s if K_M_min > 0.0 else math.inf
    sigma_dot_sq = eps_sd**2 + 2.0 * K_m_max * eps_s
    return TheoremCheck(
        k1=float(k1),
        k2=float(k2),
        eps_s=float(eps_s),
        eps_sd=float(eps_sd),
        a_M=float(a_M),
        b_m=float(b_m),
        b_M=float(b_M),
        gains_ordered=bool(k1 > k2 > 0.0),
        twisting_dominates=bool((k1 - k2) * b_m > a_M),
        twisting_converges=bool((k1 + k2) * b_m - a_M > (k1 - k2) * b_M + a_M),
        condition_12=bool(k1 * eps_s + k2 * eps_sd < k1 - k2),
        K_m_max=float(K_m_max),
        K_M_min=float(K_M_min),
        sigma_bound=float(sigma_bound),
        sigma_dot_bound=float(math.sqrt(sigma_dot_sq)) if sigma_dot_sq >= 0.0 else math.nan,
    )


def omega_of(sigma: Any, sigma_dot: Any, alpha: Any, k1: float, k2: float) -> np.ndarray:
    """Eq. (8) on arrays (``|0|^0*sign(0) = 0`` holds: NumPy's ``0**0 = 1`` times ``sign(0) = 0``)."""
    sigma = np.asarray(sigma, dtype=float)
    sigma_dot = np.asarray(sigma_dot, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    return -k1 * np.abs(sigma) ** (alpha / (2.0 - alpha)) * np.sign(sigma) - k2 * np.abs(
        sigma_dot
    ) ** alpha * np.sign(sigma_dot)


@dataclass(frozen=True)
class BoundStats:
    """Statistics of ``a`` and ``b`` over a set of samples."""

    n: int
    a_max: float  #: max |a|
    a_p99: float  #: 99th percentile of |a|
    b_min: float
    b_p01: float  #: 1st percentile of b
    b_p99: float  #: 99th percentile of b
    b_max: float

    def check(
        self, k1: float, k2: float, eps_s: float, eps_sd: float, *, robust: bool = False
    ) -> TheoremCheck:
        """Theorem 1 with these bounds: max/min, or with ``robust`` the 99th/1st percentiles."""
        if robust:
            return check_conditions(k1, k2, eps_s, eps_sd, self.a_p99, self.b_p01, self.b_p99)
        return check_conditions(k1, k2, eps_s, eps_sd, self.a_max, self.b_min, self.b_max)


@dataclass(frozen=True)
class BoundsEstimate:
    """``a(x, t)`` and ``b(x, t)`` of eq. (6) along a run, and their bounds (docs/model.md §4).

    Sample ``k`` describes the hold interval ``[t_k, t_{k+1})``; the last sample has none.
    """

    t: np.ndarray  #: t_k of each estimated sample
    a: np.ndarray  #: a(x, t) per sample (m/s^3)
    b: np.ndarray  #: b(x, t) per sample
    u_eff: np.ndarray  #: the servodistributor opening used for sign(u_eff), recorded or rebuilt
    reversal: np.ndarray  #: True near a velocity reversal (sign change of v)
    reference_jump: np.ndarray  #: True where the reference's derivatives jump (excluded everywhere)
    all_samples: BoundStats  #: every sample after t_from, except reference jumps
    excluding_reversals: BoundStats  #: the same without the samples flagged in ``reversal``
    observed_sigma_max: float  #: max |sigma_true| after t_from (m/s), to set beside eq. (13)
    observed_sigma_dot_max: float  #: max |sigma_dot_true| after t_from (m/s^2)


def _stats(a: np.ndarray, b: np.ndarray) -> BoundStats:
    if a.size == 0:
        nan = math.nan
        return BoundStats(0, nan, nan, nan, nan, nan, nan)
    abs_a = np.abs(a)
    return BoundStats(
        n=int(a.size),
        a_max=float(abs_a.max()),
        a_p99=float(np.percentile(abs_a, 99)),
        b_min=float(b.min()),
        b_p01=float(np.percentile(b, 1)),
        b_p99=float(np.percentile(b, 99)),
        b_max=float(b.max()),
    )


def _widen(mask: np.ndarray, n: int) -> np.ndarray:
    """``mask`` dilated by ``n`` samples on each side."""
    if n <= 0 or not mask.any():
        return mask
    kernel = np.ones(2 * n + 1)
    return np.convolve(mask.astype(float), kernel, mode="same") > 0.5


def _valve_opening(u: np.ndarray, t: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
    """``u_eff`` at the samples, rebuilt from the held commands ``u_k`` (docs/model.md §2 servodistributor).

    ``w_k = dead_band(u_k)``; without lag ``u_eff = w``; with ``tau_valve > 0`` the lag
    ``tau*u_eff' = w - u_eff`` under a held ``w_k`` is solved exactly from ``u_eff(t_0) = 0``:
    ``u_eff_{k+1} = w_k + (u_eff_k - w_k)*exp(-(t_{k+1} - t_k)/tau)``.
    """
    w = np.asarray(physics.dead_band(u, float(params["u_max"]), float(params.get("u_db", 0.0))), dtype=float)
    tau = float(params.get("tau_valve", 0.0))
    if tau <= 0.0:
        return w
    decay = np.exp(-np.diff(t) / tau)
    u_eff = np.empty_like(w)
    u_eff[0] = 0.0
    for k in range(w.size - 1):
        u_eff[k + 1] = w[k] + (u_eff[k] - w[k]) * decay[k]
    return u_eff


#: Trace keys :func:`estimate_bounds` reads; ``u_eff`` and ``omega`` are optional (see there).
REQUIRED_TRACE_KEYS = ("t", "y", "v", "a", "p_P", "p_N", "y_ref", "dy_ref", "ddy_ref", "u")


def estimate_bounds(
    trace: Mapping[str, Any],
    bench_params: Mapping[str, Any],
    lam: float = 15.0,
    k1: float = 3000.0,
    k2: float = 1500.0,
    *,
    t_from: float = 0.0,
    reversal_window: float = 5e-3,
    nominal: NominalModel | None = None,
) -> BoundsEstimate:
    """Estimate ``a(x, t)`` and ``b(x, t)`` of eq. (6) along a recorded run (docs/model.md §4).

    Parameters
    ----------
    trace
        mapping of equal-length arrays, one entry per sample ``t_k``: the bench's *true* ``t, y,
        v, a, p_P, p_N``, the reference ``y_ref, dy_ref, ddy_ref``, the command ``u``; and either
        ``omega`` or the controller's ``sigma, sigma_dot, alpha`` (from which eq. 8 gives
        ``omega``); optionally ``u_eff`` (the servodistributor's effective opening), which is
        otherwise rebuilt from ``u`` (dead band, then the exact solution of the valve lag from
        ``u_eff(t_0) = 0``; the bench FMU of docs/model.md §3 does not output ``u_eff``).
    bench_params
        the bench's parameters of the run (docs/model.md §2.2 names, ``flow_model`` included).
    lam, k1, k2
        the controller's ``lam`` and gains (``k1``, ``k2`` only to rebuild ``omega``).
    t_from
        samples before ``t_from`` (the reaching phase) are left out of the statistics.
    reversal_window
        half-width (s) of the window flagged around each velocity reversal.
    nominal
        the controller's model; default :func:`controller.nominal.nominal_model`.

    Notes
    -----
    ``sigma''_true`` over the hold interval ``[t_k, t_{k+1})`` is the forward difference of the
    true ``sigma_dot = a - ddy_ref + lam*(v - dy_ref)`` built from the bench's exact ``a``:
    ``(sigma_dot_{k+1} - sigma_dot_k)/(t_{k+1} - t_k)``, the mean of ``sigma''`` over the interval
    on which ``omega_k`` is held, so ``a_k = sigma''_k - b_k*omega_k`` is the mean perturbation
    the law saw over its sample. ``b_k = Phi_true(x_k, sign u_eff_k)/Phi_nom(x_k, sign u_k)``
    at the true state (``sign nu = sign u`` since ``Phi_nom > 0``). Samples where ``dy_ref`` or
    ``ddy_ref`` jump (the paper's reference at 20 s and 40 s) put a Dirac into ``sigma''`` that
    is the reference's, not the plant's: they are flagged in ``reference_jump`` and left out.
    """
    missing = [key for key in REQUIRED_TRACE_KEYS if key not in trace]
    if "omega" not in trace:
        missing += [key for key in ("sigma", "sigma_dot", "alpha") if key not in trace]
    if missing:
        raise ValueError(f"estimate_bounds: the trace lacks {', '.join(missing)}")
    col = {
        key: np.asarray(trace[key], dtype=float)
        for key in trace
        if key in (*REQUIRED_TRACE_KEYS, "omega", "sigma", "sigma_dot", "alpha", "u_eff", "dddy_ref")
    }
    n = col["t"].size
    if n < 3 or any(x.shape != (n,) for x in col.values()):
        raise ValueError("estimate_bounds: the trace's arrays must be 1-D, of one length >= 3")

    truth = NominalModel(bench_params)
    nominal = nominal if nominal is not None else nominal_model()
    t, y, v, p_P, p_N = col["t"], col["y"], col["v"], col["p_P"], col["p_N"]
    dy_ref, ddy_ref = col["dy_ref"], col["ddy_ref"]

    u_eff = col["u_eff"] if "u_eff" in col else _valve_opening(col["u"], t, truth.params)
    omega = col["omega"] if "omega" in col else omega_of(col["sigma"], col["sigma_dot"], col["alpha"], k1, k2)

    sigma_true = v - dy_ref + lam * (y - col["y_ref"])
    sigma_dot_true = col["a"] - ddy_ref + lam * (v - dy_ref)
    h = np.diff(t)
    sigma_ddot = np.diff(sigma_dot_true) / h

    k = slice(0, n - 1)
    b = truth.Phi(y[k], p_P[k], p_N[k], np.sign(u_eff[k])) / nominal.Phi(
        y[k], p_P[k], p_N[k], np.sign(col["u"][k])
    )
    a = sigma_ddot - b * omega[k]

    reversal = _widen(np.sign(v[:-1]) != np.sign(v[1:]), round(reversal_window / float(np.median(h))))
    # A jump of a reference derivative shows as a one-sample departure from the trapezoidal rule.
    jump = np.abs(np.diff(dy_ref) - 0.5 * h * (ddy_ref[:-1] + ddy_ref[1:])) > 1e-9 + 1e-6 * np.abs(
        np.diff(dy_ref)
    )
    if "dddy_ref" in col:
        dddy = col["dddy_ref"]
        jump |= np.abs(np.diff(ddy_ref) - 0.5 * h * (dddy[:-1] + dddy[1:])) > 1e-9 + 1e-6 * np.abs(
            np.diff(ddy_ref)
        )
    jump = _widen(jump, 1)

    keep = (t[k] >= t_from) & ~jump
    after = t >= t_from
    return BoundsEstimate(
        t=t[k],
        a=a,
        b=b,
        u_eff=u_eff[k],
        reversal=reversal,
        reference_jump=jump,
        all_samples=_stats(a[keep], b[keep]),
        excluding_reversals=_stats(a[keep & ~reversal], b[keep & ~reversal]),
        observed_sigma_max=float(np.max(np.abs(sigma_true[after]))) if after.any() else math.nan,
        observed_sigma_dot_max=float(np.max(np.abs(sigma_dot_true[after]))) if after.any() else math.nan,
    )
