"""The paper's sliding-mode position controller, eqs. (2), (5) and (8), docs/model.md §4."""

from __future__ import annotations

from . import compiled, constants, settings
from .base import Controller, ControlOutput, Measurement, Reference
from .laws import ExponentPolicy, homogeneous_omega
from .nominal import NominalModel, nominal_model
from .sensing import Sensing

_NAN = float("nan")


class SlidingModeController(Controller):
    """Sliding-mode control of the actuator's position (paper section III, docs/model.md §4).

    At each sample ``t_k`` (period ``Ts``, zero-order hold), from the measured ``y``, ``p_P``,
    ``p_N`` and the estimates ``v_hat``, ``a_hat`` of the sensing chain::

        sigma     = v_hat - dy_ref + lam*(y - y_ref)                          (2)
        sigma_dot = a_hat - ddy_ref + lam*(v_hat - dy_ref)
        omega     = -k1*|sigma|^(alpha/(2-alpha))*sign(sigma)
                    - k2*|sigma_dot|^alpha*sign(sigma_dot)                    (8)
        nu        = -Psi_nom + omega,   s = sign(nu)
        u         = clip(nu / Phi_nom(s), -u_max, u_max),   u = 0 if nu = 0   (5)

    with ``alpha`` from the exponent policy (twisting, linear, eq. 9 switching, eq. 15 continuous)
    and ``Psi_nom``, ``Phi_nom`` the nominal model of :mod:`controller.nominal` evaluated at the
    measured pressures, the measured position and ``v_hat``. The command is applied at once, or
    at the next sample with ``delay_samples = 1`` (docs/model.md §9).

    Parameters
    ----------
    policy
        the exponent policy (:mod:`controller.laws`).
    Ts
        sampling period (s), default 0.2 ms.
    k1, k2
        gains of eq. (8), paper values 3000 and 1500.
    lam
        slope of the sliding variable, eq. (2) (1/s), default 15 (docs/model.md §4).
    u_max
        command limit (V), default 10.
    delay_samples
        0 (default) or 1: with 1, the command computed at ``t_k`` is applied at ``t_{k+1}``
        (``u_{-1} = 0``), a board that computes within the period and writes at the next tick
        (docs/model.md §9); the other outputs (``sigma``, ``alpha``, ...) stay those of ``t_k``.
    sensing
        the sensing chain; default: the Levant differentiator with ``L = 1e3`` and no noise.
    nominal
        the controller's model; default :func:`controller.nominal.nominal_model` (polynomial flows).
    """

    def __init__(
        self,
        policy: ExponentPolicy,
        *,
        Ts: float = 2e-4,
        k1: float = 3000.0,
        k2: float = 1500.0,
        lam: float = 15.0,
        u_max: float = 10.0,
        delay_samples: int = 0,
        sensing: Sensing | None = None,
        nominal: NominalModel | None = None,
    ) -> None:
        settings.check(Ts=Ts, lam=lam, u_max=u_max, delay_samples=delay_samples)
        self.policy = policy
        self.Ts = float(Ts)
        self.k1 = float(k1)
        self.k2 = float(k2)
        self.lam = float(lam)
        self.u_max = float(u_max)
        self.delay_samples = int(delay_samples)
        self._u_held = 0.0
        self.sensing = sensing if sensing is not None else Sensing("differentiator", Ts=self.Ts)
        if abs(self.sensing.Ts - self.Ts) > 1e-12 * self.Ts:
            raise ValueError(
                f"sensing.Ts = {self.sensing.Ts!r} differs from the controller's Ts = {self.Ts!r}"
            )
        self.nominal = nominal if nominal is not None else nominal_model()
        self._hoist()

    def _hoist(self) -> None:
        """Pack every constant step() needs into one tuple (one attribute lookup per sample) and
        bind the per-sample callables, so step() does no chained attribute lookup."""
        self._measure = self.sensing.measure
        self._alpha_of = self.policy.__call__
        m = self.nominal
        phi, plus, minus = m.float_coefficients()
        if not len(phi) == len(plus) == len(minus) == 6:
            raise ValueError("the nominal model must be the 5th-order polynomial of docs/model.md §2.1")
        psi = constants.psi_terms(m.M, m.S, m.k, m.b_v, self.lam)
        #: ``smc_state``'s constants of the nominal model (:mod:`controller.constants`), for the twin
        self.nominal_constants = {"phi": phi, "plus": plus, "minus": minus, "V0": m.V0, "S": m.S, **psi,
                                  "b_v": m.b_v}
        self._const = (
            *phi,
            *plus,
            *minus,
            m.V0,
            m.S,
            psi["c_v"],  # velocity term of Psi_nom
            psi["c_f"],  # force term of Psi_nom
            m.b_v,
            self.lam,
            self.k1,
            self.k2,
            self.u_max,
        )

    def reset(self) -> None:
        """Restart the sensing chain (noise streams, differentiator), the exponent policy and the
        held command (``u_{-1} = 0``), and re-read the gains, the sensing chain and the policy (so
        changing one then calling reset() takes effect)."""
        self.sensing.reset()
        self.policy.reset()
        self._u_held = 0.0
        self._hoist()

    @property
    def runs_the_paper_law(self) -> bool:
        """Whether this object's :meth:`step` is this class's (a subclass may change the law)."""
        return type(self).step is SlidingModeController.step

    def native(self) -> compiled.NativeSlidingMode | None:
        """The compiled twin of this controller in its current state (:mod:`controller.compiled`),
        bit-identical to :meth:`step`; ``None`` if a piece (a subclass's ``step``, another policy
        or sensing class) has no twin."""
        return compiled.NativeSlidingMode(self) if compiled.supports(self) else None

    def step(self, t: float, measured: Measurement, reference: Reference) -> ControlOutput:
        """The command held over ``[t, t + Ts)``; see the class docstring for the law."""
        y, v_hat, a_hat, p_P, p_N = self._measure(measured)
        y_ref, dy_ref, ddy_ref, dddy_ref = reference
        (
            f0, f1, f2, f3, f4, f5,
            i0, i1, i2, i3, i4, i5,
            o0, o1, o2, o3, o4, o5,
            V0, S, c_v, c_f, b_v, lam, k1, k2, u_max,
        ) = self._const  # fmt: skip
        ev = v_hat - dy_ref
        sigma = ev + lam * (y - y_ref)
        sigma_dot = a_hat - ddy_ref + lam * ev
        alpha = self._alpha_of(sigma, sigma_dot)
        omega = homogeneous_omega(sigma, sigma_dot, alpha, k1, k2)

        # Nominal model (docs/model.md §4), pressures in bar for the polynomial coefficients.
        xP = p_P * 1e-5
        xN = p_N * 1e-5
        V_P = V0 + S * y
        V_N = V0 - S * y
        if V_P == 0.0 or V_N == 0.0:  # a position beyond a chamber's end: the model has no value
            u = _NAN
        else:
            phi_P = ((((f5 * xP + f4) * xP + f3) * xP + f2) * xP + f1) * xP + f0
            phi_N = ((((f5 * xN + f4) * xN + f3) * xN + f2) * xN + f1) * xN + f0
            Psi_nom = (
                phi_P / V_P
                - phi_N / V_N
                - c_v * v_hat * (p_P / V_P + p_N / V_N)
                + c_f * (S * (p_P - p_N) - b_v * v_hat)
                - dddy_ref
                - lam * ddy_ref
            )
            nu = omega - Psi_nom
            if nu > 0.0 or nu < 0.0:
                if nu > 0.0:  # s = +1: supply into P (psi_plus), exhaust from N (psi_minus)
                    Phi_nom = (((((i5 * xP + i4) * xP + i3) * xP + i2) * xP + i1) * xP + i0) / V_P + (
                        ((((o5 * xN + o4) * xN + o3) * xN + o2) * xN + o1) * xN + o0
                    ) / V_N
                else:  # s = -1: exhaust from P (psi_minus), supply into N (psi_plus)
                    Phi_nom = (((((o5 * xP + o4) * xP + o3) * xP + o2) * xP + o1) * xP + o0) / V_P + (
                        ((((i5 * xN + i4) * xN + i3) * xN + i2) * xN + i1) * xN + i0
                    ) / V_N
                if Phi_nom == 0.0:  # only for non-finite measurements (volumes of infinite size)
                    u = _NAN
                else:
                    u = nu / Phi_nom
                    if u > u_max:
                        u = u_max
                    elif u < -u_max:
                        u = -u_max
            else:  # nu = 0 gives u = 0 (eq. 5); a NaN nu stays NaN for the bench to refuse
                u = nu * 0.0
        if self.delay_samples:  # the command computed at t_k is applied at t_{k+1}
            u, self._u_held = self._u_held, u
        return ControlOutput(u, sigma, sigma_dot, alpha, v_hat, a_hat)
