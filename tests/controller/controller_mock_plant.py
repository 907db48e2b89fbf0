"""A mock plant for the laws: ``sigma'' = a(t) + b(t)*omega`` with ``omega`` held over ``Ts``.

Integrated by RK4 on ``n_sub`` equal substeps of each hold interval, so the integration error
(order ``(Ts/n_sub)^4``) is far below the sampling effects the tests measure.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from controller.laws import ExponentPolicy, homogeneous_omega

#: Perturbation of the mock plant: |a| <= A_M, B_MIN <= b <= B_MAX (eq. 7).
A_M = 300.0
B_MIN, B_MAX = 0.8, 1.2


def a_default(t: float) -> float:
    return A_M * math.sin(7.0 * t + 0.3)


def b_default(t: float) -> float:
    return 1.0 + 0.2 * math.sin(5.0 * t)


def simulate(
    policy: ExponentPolicy,
    Ts: float,
    duration: float,
    sigma0: float = 0.05,
    sigma_dot0: float = 0.0,
    k1: float = 3000.0,
    k2: float = 1500.0,
    a: Callable[[float], float] = a_default,
    b: Callable[[float], float] = b_default,
    n_sub: int = 4,
) -> dict[str, np.ndarray]:
    """Sampled closed loop; returns the samples ``t_k, sigma_k, sigma_dot_k, alpha_k, omega_k``."""
    n = round(duration / Ts)
    h = Ts / n_sub
    s, sd = sigma0, sigma_dot0
    out = np.empty((n, 5))
    policy.reset()
    for k in range(n):
        t = k * Ts
        alpha = policy(s, sd)
        w = homogeneous_omega(s, sd, alpha, k1, k2)
        out[k] = (t, s, sd, alpha, w)
        for j in range(n_sub):
            tj = t + j * h
            f1 = a(tj) + b(tj) * w
            f2 = a(tj + 0.5 * h) + b(tj + 0.5 * h) * w
            f4 = a(tj + h) + b(tj + h) * w
            # sigma' = sd, sd' = f(t): RK4 with f independent of the state
            s += h * sd + h * h / 6.0 * (f1 + 2.0 * f2)
            sd += h / 6.0 * (f1 + 4.0 * f2 + f4)
    return {
        "t": out[:, 0],
        "sigma": out[:, 1],
        "sigma_dot": out[:, 2],
        "alpha": out[:, 3],
        "omega": out[:, 4],
    }
