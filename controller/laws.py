"""The homogeneous law of the paper, eq. (8), and its four exponent policies (eqs. 9 and 15).

Everything here is plain-float Python (no NumPy): the master calls it 300 000 times per
60 s scenario.

Sign conventions (docs/model.md §4)
-------------------------
``sign(0) = 0`` and ``|x|^0 * sign(x) = sign(x)``, so that ``|0|^0 * sign(0) = 0`` (Python's
``0.0 ** 0 == 1`` would say otherwise: :func:`signed_power` handles ``x = 0`` explicitly). A NaN
stays NaN, so that a broken measurement reaches the bench (which refuses it) instead of being
silently read as 0.

Powers are the portable ``pow`` of :mod:`fmu_plant.portable` (the same bits on every platform,
and as the compiled twin computes them), not Python's ``**``, which calls the C library's.
"""

from __future__ import annotations

from fmu_plant import portable

from . import settings


def sign(x: float) -> float:
    """``sign(x)`` in {-1, 0, +1} with ``sign(0) = 0`` (docs/model.md §4); NaN gives NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x * 0.0


_pow = portable.pow


def signed_power(x: float, p: float) -> float:
    """``|x|^p * sign(x)``, with ``|x|^0 * sign(x) = sign(x)`` and therefore 0 at ``x = 0``."""
    if x > 0.0:
        return _pow(x, p)
    if x < 0.0:
        return -_pow(-x, p)
    return x * 0.0


def homogeneous_omega(sigma: float, sigma_dot: float, alpha: float, k1: float, k2: float) -> float:
    """The paper's law, eq. (8)::

        omega = -k1*|sigma|^(alpha/(2-alpha))*sign(sigma) - k2*|sigma_dot|^alpha*sign(sigma_dot)

    ``alpha = 0`` is the twisting algorithm ``-k1*sign(sigma) - k2*sign(sigma_dot)``, ``alpha = 1``
    the linear state feedback ``-k1*sigma - k2*sigma_dot``; both are taken on their own branch,
    which is exact and avoids two ``pow`` calls on the hot path.
    """
    if alpha == 0.0:
        return -k1 * sign(sigma) - k2 * sign(sigma_dot)
    if alpha == 1.0:
        return -k1 * sigma - k2 * sigma_dot
    return -k1 * signed_power(sigma, alpha / (2.0 - alpha)) - k2 * signed_power(sigma_dot, alpha)


class ExponentPolicy:
    """How the exponent ``alpha`` of eq. (8) is chosen at each sample.

    ``policy(sigma, sigma_dot)`` returns the ``alpha_k`` that ``omega_k`` uses at this sample and
    advances the policy's own state, if any, to the next sample. ``reset()`` restores the initial
    state. ``name`` is the scenario's ``controller.type``.
    """

    name: str = ""

    def reset(self) -> None:
        """Return to the initial state (stateless policies have none)."""

    def __call__(self, sigma: float, sigma_dot: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError


class Twisting(ExponentPolicy):
    """``alpha = 0``: the twisting algorithm (paper [8]).

    Eq. (8) becomes ``omega = -k1*sign(sigma) - k2*sign(sigma_dot)``.
    """

    name = "twisting"

    def __call__(self, sigma: float, sigma_dot: float) -> float:
        return 0.0


class Linear(ExponentPolicy):
    """``alpha = 1``: the linear state feedback; eq. (8) is ``-k1*sigma - k2*sigma_dot``."""

    name = "linear"

    def __call__(self, sigma: float, sigma_dot: float) -> float:
        return 1.0


class Switching(ExponentPolicy):
    """The paper's switching exponent, eq. (9)::

        alpha = 1   if |sigma| < eps_s and |sigma_dot| < eps_sd      (inside D of eq. 10)
                0   otherwise

    Strict inequalities, as the paper writes them: on the border of ``D`` the twisting law acts.
    """

    name = "switching"

    def __init__(self, eps_s: float = 0.01, eps_sd: float = 0.9) -> None:
        settings.check(eps_s=eps_s, eps_sd=eps_sd)
        self.eps_s = float(eps_s)
        self.eps_sd = float(eps_sd)

    def __call__(self, sigma: float, sigma_dot: float) -> float:
        if abs(sigma) < self.eps_s and abs(sigma_dot) < self.eps_sd:
            return 1.0
        return 0.0


class Continuous(ExponentPolicy):
    """The paper's continuous exponent, eq. (15), as docs/model.md §4 reads it (a limited integrator)::

        beta_k      = k_alpha * (-1 + sign(eps_s - |sigma_k|) + sign(eps_sd - |sigma_dot_k|))
        alpha_0     = 0
        alpha_{k+1} = clip(alpha_k + Ts*beta_k, 0, 1)

    and ``omega_k`` uses ``alpha_k`` (the value before this sample's update). ``beta`` is
    ``+k_alpha`` when both ``|sigma| < eps_s`` and ``|sigma_dot| < eps_sd``, ``-k_alpha`` when one of
    them is outside, ``-3*k_alpha`` when both are; on a border one ``sign`` is 0, so ``beta`` is 0
    or ``-2*k_alpha`` (``sign(0) = 0``, docs/model.md §4).

    The paper's special cases ``alpha' = -1 if beta > 0 and alpha >= 1`` and ``alpha' = +1 if
    beta < 0 and alpha <= 0`` describe the integrator's output limits ("limited to 0/1"); read
    literally they would push ``alpha`` *away* from the limit it is at, the opposite of what the
    text says. Under the clip, at ``alpha = 1`` with ``beta > 0`` and at ``alpha = 0`` with
    ``beta < 0``, ``alpha`` stays at its limit; leaving a limit happens as soon as ``beta`` has the
    other sign, with no wind-up (the clip acts on the state itself).
    """

    name = "continuous"

    def __init__(self, Ts: float, k_alpha: float = 15.0, eps_s: float = 0.01, eps_sd: float = 0.7) -> None:
        settings.check(Ts=Ts, k_alpha=k_alpha, eps_s=eps_s, eps_sd=eps_sd)
        self.Ts = float(Ts)
        self.k_alpha = float(k_alpha)
        self.eps_s = float(eps_s)
        self.eps_sd = float(eps_sd)
        self.alpha = 0.0

    def reset(self) -> None:
        self.alpha = 0.0

    def __call__(self, sigma: float, sigma_dot: float) -> float:
        alpha = self.alpha
        beta = self.k_alpha * (-1.0 + sign(self.eps_s - abs(sigma)) + sign(self.eps_sd - abs(sigma_dot)))
        nxt = alpha + self.Ts * beta
        self.alpha = 0.0 if nxt < 0.0 else (1.0 if nxt > 1.0 else nxt)
        return alpha
