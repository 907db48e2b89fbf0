"""Build a controller from a scenario's ``controller`` and ``sensing`` mappings (docs/model.md §4, 7).

Built-in types (the paper's four laws, all :class:`~controller.sliding.SlidingModeController`)::

    controller:
      type: switching          # twisting | linear | switching | continuous
      k1: 3000                 # gains of eq. (8)
      k2: 1500
      lam: 15                  # eq. (2), 1/s
      eps_s: 0.01              # eq. (9)/(15) band on |sigma| (switching, continuous)
      eps_sd: 0.9              # band on |sigma_dot| (switching 0.9, continuous 0.7 by default)
      k_alpha: 15              # eq. (15) rate (continuous)
      u_max: 10                # V
      delay_samples: 0         # 0 | 1: the command of t_k applied at t_{k+1}
    sensing:
      mode: differentiator     # ideal | differentiator | linear
      L: 1000.0                # differentiator: bound of |y^(order+1)|, m/s^3 (order 2), m/s^4 (3)
      order: 2                 # differentiator: 2 | 3
      filter: 0                # differentiator: filtering order 0 | 1 | 2
      w_f: 1000.0              # linear: corner of Y(s)/(s/w_f + 1)^3, rad/s
      y_noise: 0.0             # m (std)
      y_quant: 0.0             # m (step)
      p_noise: 0.0             # Pa (std)
      p_quant: 0.0             # Pa (step)

Every key is optional; a key a built-in law does not use (``eps_s`` for ``twisting``) is accepted
and has no effect, so that scenario variants may change only ``type``. A user class is named
``type: "package.module:ClassName"`` and receives ``Ts=Ts``, the keys of ``params`` and, if its
constructor has a ``sensing`` parameter, the sensing chain built from the ``sensing`` mapping::

    controller:
      type: controller.pid:PositionPID
      params: {Kp: 200.0, Ki: 50.0, Kd: 4.0}

Unknown keys raise :class:`ValueError` naming the key.
"""

from __future__ import annotations

import importlib
import inspect
import math
import traceback
from collections.abc import Mapping
from typing import Any

from .base import Controller
from .laws import Continuous, ExponentPolicy, Linear, Switching, Twisting
from .sensing import DIFFERENTIATOR_ORDERS, FILTER_ORDERS, SENSING_MODES, Sensing
from .sliding import SlidingModeController

BUILTIN_TYPES = ("twisting", "linear", "switching", "continuous")

#: Defaults of the built-in laws' keys (docs/model.md §4). ``eps_s``/``eps_sd`` depend on the type: see
#: :data:`EPS_DEFAULTS`.
CONTROLLER_DEFAULTS: dict[str, float] = {
    "k1": 3000.0,
    "k2": 1500.0,
    "lam": 15.0,
    "k_alpha": 15.0,
    "u_max": 10.0,
}

#: ``(eps_s, eps_sd)`` per type (docs/model.md §4); the types without bands use the switching values.
EPS_DEFAULTS: dict[str, dict[str, float]] = {
    "twisting": {"eps_s": 0.01, "eps_sd": 0.9},
    "linear": {"eps_s": 0.01, "eps_sd": 0.9},
    "switching": {"eps_s": 0.01, "eps_sd": 0.9},
    "continuous": {"eps_s": 0.01, "eps_sd": 0.7},
}

#: Defaults of the ``sensing`` mapping (SI units).
SENSING_DEFAULTS: dict[str, Any] = {
    "mode": "differentiator",
    "L": 1e3,
    "order": 2,
    "filter": 0,
    "w_f": 1e3,
    "y_noise": 0.0,
    "y_quant": 0.0,
    "p_noise": 0.0,
    "p_quant": 0.0,
}

#: Everything a scenario schema needs, in one mapping.
DEFAULTS: dict[str, Any] = {
    "controller": {"type": "switching", **CONTROLLER_DEFAULTS, "eps": EPS_DEFAULTS},
    "sensing": SENSING_DEFAULTS,
    "types": BUILTIN_TYPES,
    "sensing_modes": SENSING_MODES,
}

#: ``controller.delay_samples``: the values allowed (docs/model.md §9); 0, no delay, by default.
DELAY_SAMPLES = (0, 1)

_BUILTIN_KEYS = frozenset({"type", *CONTROLLER_DEFAULTS, "eps_s", "eps_sd", "delay_samples"})
_USER_KEYS = frozenset({"type", "params"})


def _refuse_unknown(mapping: Mapping[str, Any], allowed: frozenset[str], where: str) -> None:
    for key in mapping:
        if key not in allowed:
            raise ValueError(f"unknown key {where}.{key!s}; allowed: {', '.join(sorted(allowed))}")


def _positive(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where}.{key} must be a number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{where}.{key} must be finite and > 0, got {value!r}")
    return x


def _non_negative(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where}.{key} must be a number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueError(f"{where}.{key} must be finite and >= 0, got {value!r}")
    return x


def _one_of(where: str, key: str, value: Any, allowed: tuple[int, ...]) -> int:
    if isinstance(value, bool) or value not in allowed:
        raise ValueError(f"{where}.{key} must be one of {', '.join(map(str, allowed))}, got {value!r}")
    return int(value)


def make_sensing(sensing: Mapping[str, Any] | None, Ts: float, seed: int) -> Sensing:
    """The sensing chain of a scenario's ``sensing`` mapping (defaults :data:`SENSING_DEFAULTS`)."""
    sensing = dict(sensing or {})
    _refuse_unknown(sensing, frozenset(SENSING_DEFAULTS), "sensing")
    cfg = {**SENSING_DEFAULTS, **sensing}
    if cfg["mode"] not in SENSING_MODES:
        raise ValueError(f"sensing.mode must be one of {', '.join(SENSING_MODES)}, got {cfg['mode']!r}")
    w_f = _positive("sensing", "w_f", cfg["w_f"])
    if cfg["mode"] == "linear" and w_f * Ts > 1.0:
        raise ValueError(f"sensing.w_f must be at most 1/Ts = {1.0 / Ts:g} rad/s (the filter's stability), got {w_f!r}")
    return Sensing(
        cfg["mode"],
        Ts=Ts,
        L=_positive("sensing", "L", cfg["L"]),
        order=_one_of("sensing", "order", cfg["order"], DIFFERENTIATOR_ORDERS),
        filter=_one_of("sensing", "filter", cfg["filter"], FILTER_ORDERS),
        w_f=w_f,
        y_noise=_non_negative("sensing", "y_noise", cfg["y_noise"]),
        y_quant=_non_negative("sensing", "y_quant", cfg["y_quant"]),
        p_noise=_non_negative("sensing", "p_noise", cfg["p_noise"]),
        p_quant=_non_negative("sensing", "p_quant", cfg["p_quant"]),
        seed=seed,
    )


def _import_failure(exc: Exception) -> str:
    """``ExcType: message`` of a module that failed to import, with the file and line where it
    failed when that is in the module or one it imports (not in the import machinery)."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{type(exc).__name__}: {exc.msg}, at {exc.filename}:{exc.lineno}"
    machinery = {__file__, importlib.__file__}
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if f.filename not in machinery and not f.filename.startswith("<frozen")]
    at = f", at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return f"{type(exc).__name__}: {exc}{at}"


def load_user_class(spec: str) -> type[Controller]:
    """The class named ``"package.module:ClassName"``; it must subclass :class:`Controller`.
    Raises :class:`ValueError` saying what is wrong (the scenario's validation prefixes its line)."""
    module_name, sep, class_name = spec.partition(":")
    if not sep or not module_name or not class_name:
        raise ValueError(f"must be one of {', '.join(BUILTIN_TYPES)} or of the form 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # whatever the module's own code raised while it ran
        raise ValueError(f"cannot import module {module_name!r}: {_import_failure(exc)}") from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f"module {module_name!r} has no {class_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ValueError(f"{spec!r} is not a subclass of controller.base.Controller")
    return cls


def make_controller(
    config: Mapping[str, Any], sensing: Mapping[str, Any] | None, Ts: float, seed: int
) -> Controller:
    """A controller from the scenario's ``controller`` and ``sensing`` mappings.

    Parameters
    ----------
    config
        the ``controller`` mapping: ``type`` (a built-in name or ``"module:Class"``) and the keys
        described in this module's docstring.
    sensing
        the ``sensing`` mapping. A user class whose constructor has a ``sensing`` parameter
        receives the :class:`~controller.sensing.Sensing` chain built from it; for one without,
        a mapping that changes any default is refused (it could not apply).
    Ts
        sampling period (s), the master's macro step.
    seed
        the scenario's seed (sensor noise).
    """
    Ts = _positive("scenario", "Ts", Ts)
    config = dict(config)
    kind = config.get("type", DEFAULTS["controller"]["type"])
    if not isinstance(kind, str):
        raise ValueError(f"controller.type must be a string, got {kind!r}")
    if kind not in BUILTIN_TYPES:
        _refuse_unknown(config, _USER_KEYS, "controller")
        raw_params = config.get("params") or {}
        if not isinstance(raw_params, Mapping):
            raise ValueError(f"controller.params must be a mapping, got {raw_params!r}")
        params = dict(raw_params)
        try:
            cls = load_user_class(kind)
        except ValueError as exc:
            raise ValueError(f"controller.type {kind!r}: {exc}") from exc
        chain = make_sensing(sensing, Ts, seed)
        if "sensing" in inspect.signature(cls).parameters:
            if "sensing" in params:
                raise ValueError(
                    "controller.params.sensing: give the sensing chain in the scenario's sensing mapping"
                )
            params["sensing"] = chain
        elif sensing and {**SENSING_DEFAULTS, **sensing} != SENSING_DEFAULTS:
            raise ValueError(
                f"controller.type {kind!r} takes no 'sensing' argument, so the scenario's sensing "
                "mapping cannot apply to it; remove it or give the class a 'sensing' parameter"
            )
        try:
            return cls(Ts=Ts, **params)
        except TypeError as exc:
            raise ValueError(f"controller.params do not fit {kind}: {exc}") from exc

    _refuse_unknown(config, _BUILTIN_KEYS, "controller")
    cfg: dict[str, Any] = {**CONTROLLER_DEFAULTS, **EPS_DEFAULTS[kind], **config}
    gains = {key: _positive("controller", key, cfg[key]) for key in (*CONTROLLER_DEFAULTS, "eps_s", "eps_sd")}
    policy: ExponentPolicy
    if kind == "twisting":
        policy = Twisting()
    elif kind == "linear":
        policy = Linear()
    elif kind == "switching":
        policy = Switching(gains["eps_s"], gains["eps_sd"])
    else:
        policy = Continuous(Ts, gains["k_alpha"], gains["eps_s"], gains["eps_sd"])
    return SlidingModeController(
        policy,
        Ts=Ts,
        k1=gains["k1"],
        k2=gains["k2"],
        lam=gains["lam"],
        u_max=gains["u_max"],
        delay_samples=_one_of("controller", "delay_samples", cfg.get("delay_samples", 0), DELAY_SAMPLES),
        sensing=make_sensing(sensing, Ts, seed),
    )
