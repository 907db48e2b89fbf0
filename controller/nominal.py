"""The controller's model of the bench: ``Psi`` and ``Phi`` of the paper's eq. (3), docs/model.md §4.

``sigma'' = Psi + Phi*u`` (paper eq. 3) with, for the sign ``s`` of the command::

    Psi    = S*k*r*T/M * (phi(p_P)/V_P - phi(p_N)/V_N) - S^2*k*v/M * (p_P/V_P + p_N/V_N)
             + (M*lam - b_v)/M^2 * (S*(p_P - p_N) - b_v*v) - dddy_ref - lam*ddy_ref
    Phi(s) = S*k*r*T/M * (psi(p_P, s)/V_P + psi(p_N, -s)/V_N)

``F_ext`` and its derivative are unknown to the controller (taken as 0), and so are the Coulomb
friction, the end stops and the servodistributor's lag and dead band.

Psi branch ``psi(p, s)``
------------------------
Chamber P receives ``q(u, p_P)`` and chamber N ``q(-u, p_N)`` (docs/model.md §2), so with ``s = sign(u)``
chamber P uses ``psi(p_P, s)`` and chamber N ``psi(p_N, -s)``, where ``psi(p, +1) = psi_plus(p)``
(supply to chamber) and ``psi(p, -1) = psi_minus(p)`` (chamber to exhaust). For ``s = 0`` the
command is 0 whatever ``Phi`` is (eq. 5: ``u = 0`` when ``nu = 0``), so the branch never acts on
the bench; ``psi(p, 0)`` is then defined as the mean ``(psi_plus + psi_minus)/2``, which makes
``Phi(0) = (Phi(+1) + Phi(-1))/2``: a finite, positive value for the diagnostics of eq. (6).

The same code serves two parameter sets:

* :func:`nominal_model` - what the controller knows (docs/model.md §2.2 defaults, polynomial flow model,
  ``phi_scale = psi_scale = 1``, ``F_c = 0``, ``tau_valve = 0``, ``T = 293``);
* ``NominalModel(params)`` with any bench parameters (ISO 6358 or polynomial, scales, ``T``): the
  "true" ``Psi``/``Phi`` used to estimate ``a`` and ``b`` of eq. (6) (:mod:`controller.theorem`).

The array methods call :func:`fmu_plant.physics.flow_terms`; the controller's per-sample path
(:meth:`NominalModel.float_coefficients`) uses the coefficients of
:func:`fmu_plant.physics.polynomial_fit`, scaled once, evaluated by Horner's rule on floats.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fmu_plant import physics

from . import constants

#: What the controller's nominal model changes from the bench defaults (docs/model.md §2.2, last paragraph).
NOMINAL_OVERRIDES: dict[str, Any] = {
    "flow_model": "polynomial",
    "phi_scale": 1.0,
    "psi_scale": 1.0,
    "F_c": 0.0,
    "tau_valve": 0.0,
    "T": 293.0,
}


def nominal_parameters() -> dict[str, Any]:
    """The bench parameters the controller's nominal model uses (docs/model.md §2.2)."""
    params: dict[str, Any] = dict(physics.bench_defaults())
    params.update(NOMINAL_OVERRIDES)
    return params


def _flow_model_code(flow_model: Any) -> int:
    if isinstance(flow_model, str):
        if flow_model not in physics.FLOW_MODELS:
            raise ValueError(f"flow_model must be one of {sorted(physics.FLOW_MODELS)}, got {flow_model!r}")
        return physics.FLOW_MODELS[flow_model]
    code = int(flow_model)
    if code not in physics.FLOW_MODELS.values():
        raise ValueError(f"flow_model must be 0 (polynomial) or 1 (iso6358), got {flow_model!r}")
    return code


class NominalModel:
    """``Psi`` and ``Phi`` of eq. (3) for one bench parameter set (floats or NumPy arrays).

    Parameters
    ----------
    params
        bench parameters by docs/model.md §2.2 name; missing ones take the docs/model.md §2.2 default, and
        ``flow_model`` (``"polynomial"``/``"iso6358"`` or 0/1) defaults to ``"iso6358"`` (the
        bench's truth). Parameters that ``Psi``/``Phi`` do not involve (friction, stops, valve)
        are accepted and ignored.
    """

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        merged: dict[str, Any] = {"flow_model": "iso6358", **physics.bench_defaults()}
        merged.update(params or {})
        self.params = merged
        self.flow_model = _flow_model_code(merged["flow_model"])
        self.M = float(merged["M"])
        self.V0 = float(merged["V0"])
        self.S = float(merged["S"])
        self.b_v = float(merged["b_v"])
        self.k = float(merged["k"])
        self.r = float(merged["r"])
        self.T = float(merged["T"])
        self.C_max = float(merged["C_max"])
        self.C_leak = float(merged["C_leak"])
        self.u_max = float(merged["u_max"])
        self.phi_scale = float(merged["phi_scale"])
        self.psi_scale = float(merged["psi_scale"])
        #: ``S*k*r*T/M``, the gain from a chamber's mass flow over its volume to ``sigma''``.
        self.flow_gain = constants.flow_gain(self.S, self.k, self.r, self.T, self.M)

    def flow_terms(self, p: Any) -> tuple[Any, Any, Any]:
        """``(phi_scale*phi, psi_scale*psi_plus, psi_scale*psi_minus)`` at pressure ``p`` (Pa)."""
        phi, psi_plus, psi_minus = physics.flow_terms(
            self.flow_model, p, self.T, self.C_max, self.C_leak, self.u_max
        )
        return self.phi_scale * phi, self.psi_scale * psi_plus, self.psi_scale * psi_minus

    def Psi(self, y: Any, v: Any, p_P: Any, p_N: Any, ddy_ref: Any, dddy_ref: Any, lam: float) -> Any:
        """``Psi`` of eq. (3) with ``F_ext = dF_ext/dt = 0`` (docs/model.md §4), in m/s^3."""
        V_P, V_N = physics.chamber_volumes(y, self.V0, self.S)
        phi_P = self.flow_terms(p_P)[0]
        phi_N = self.flow_terms(p_N)[0]
        M, S, b_v = self.M, self.S, self.b_v
        return (
            self.flow_gain * (phi_P / V_P - phi_N / V_N)
            - S * S * self.k * v / M * (p_P / V_P + p_N / V_N)
            + (M * lam - b_v) / (M * M) * (S * (p_P - p_N) - b_v * v)
            - dddy_ref
            - lam * ddy_ref
        )

    def Phi(self, y: Any, p_P: Any, p_N: Any, s: Any) -> Any:
        """``Phi(s)`` of eq. (3): ``S*k*r*T/M * (psi(p_P, s)/V_P + psi(p_N, -s)/V_N)``, in m/s^3/V.

        ``s`` is ``sign(u)`` (a float or an array in {-1, 0, +1}); see the module's note on ``s = 0``.
        """
        V_P, V_N = physics.chamber_volumes(y, self.V0, self.S)
        _, plus_P, minus_P = self.flow_terms(p_P)
        _, plus_N, minus_N = self.flow_terms(p_N)
        s = np.sign(s)
        psi_P = np.where(s > 0, plus_P, np.where(s < 0, minus_P, 0.5 * (plus_P + minus_P)))
        psi_N = np.where(s > 0, minus_N, np.where(s < 0, plus_N, 0.5 * (plus_N + minus_N)))
        out = self.flow_gain * (psi_P / V_P + psi_N / V_N)
        return float(out) if np.ndim(out) == 0 else out

    def float_coefficients(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Coefficients, in increasing powers of ``p`` in bar, of ``flow_gain*phi``,
        ``flow_gain*psi_plus`` and ``flow_gain*psi_minus`` (polynomial model only).

        They are :func:`controller.constants.flow_coefficients`:
        :func:`fmu_plant.physics.polynomial_fit`'s coefficients times the factors of
        :func:`fmu_plant.physics.flow_terms_poly` (``C_leak*sqrt(T0/T)``,
        ``C_max/u_max*sqrt(T0/T)``) and the uncertainty scales, so the controller's per-sample
        evaluation needs no NumPy call.
        """
        if self.flow_model != physics.FLOW_MODELS["polynomial"]:
            raise ValueError("float_coefficients() exists for the polynomial flow model only")
        c = constants.flow_coefficients(self.S, self.k, self.r, self.T, self.M, self.C_max, self.C_leak, self.u_max,
                                        self.phi_scale, self.psi_scale)
        return c["phi"], c["plus"], c["minus"]


def nominal_model() -> NominalModel:
    """The controller's nominal model ``Psi_nom``, ``Phi_nom`` (docs/model.md §4)."""
    return NominalModel(nominal_parameters())
