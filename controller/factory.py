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
import traceback
from collections.abc import Mapping
from typing import Any

from . import settings
from .base import Controller
from .laws import Continuous, ExponentPolicy, Linear, Switching, Twisting
from .sensing import SENSING_MODES, Sensing
from .sliding import SlidingModeController

BUILTIN_TYPES = settings.LAW_TYPES

#: Defaults of the built-in laws' keys (docs/model.md §4, the table :mod:`controller.settings`).
#: ``eps_s``/``eps_sd`` depend on the type: see :data:`EPS_DEFAULTS`.
CONTROLLER_DEFAULTS: dict[str, float] = {p.name: p.value for p in settings.LAW_SETTINGS
                                         if p.name not in ("eps_s", "eps_sd")}

#: ``(eps_s, eps_sd)`` per type (docs/model.md §4); the types without bands use the switching values.
EPS_DEFAULTS = settings.EPS_DEFAULTS

#: Defaults of the ``sensing`` mapping (SI units).
SENSING_DEFAULTS: dict[str, Any] = {
    "mode": settings.DEFAULT_CHOICES["mode"],
    "L": settings.ROWS["L"].value,
    "order": settings.DEFAULT_CHOICES["order"],
    "filter": settings.DEFAULT_CHOICES["filter"],
    **{p.name: p.value for p in settings.SENSING_SETTINGS if p.name != "L"},
}

#: Everything a scenario schema needs, in one mapping.
DEFAULTS: dict[str, Any] = {
    "controller": {"type": settings.DEFAULT_CHOICES["type"], **CONTROLLER_DEFAULTS, "eps": EPS_DEFAULTS},
    "sensing": SENSING_DEFAULTS,
    "types": BUILTIN_TYPES,
    "sensing_modes": SENSING_MODES,
}

#: ``controller.delay_samples``: the values allowed (docs/model.md §9); 0, no delay, by default.
DELAY_SAMPLES = settings.DELAY_SAMPLES

_BUILTIN_KEYS = frozenset({"type", *CONTROLLER_DEFAULTS, "eps_s", "eps_sd", "delay_samples"})
_USER_KEYS = frozenset({"type", "params"})


def _refuse_unknown(mapping: Mapping[str, Any], allowed: frozenset[str], where: str) -> None:
    for key in mapping:
        if key not in allowed:
            raise ValueError(f"unknown key {where}.{key!s}; allowed: {', '.join(sorted(allowed))}")


def _checked(where: str, key: str, value: Any, row: str | None = None) -> Any:
    """``value`` if the setting ``row`` (default ``key``) of :mod:`controller.settings` allows it."""
    problem = settings.violation(row or key, value)
    if problem:
        raise ValueError(f"{where}.{key} {problem}, got {value!r}")
    return value if (row or key) in settings.CHOICES else float(value)


def make_sensing(sensing: Mapping[str, Any] | None, Ts: float, seed: int) -> Sensing:
    """The sensing chain of a scenario's ``sensing`` mapping (defaults :data:`SENSING_DEFAULTS`)."""
    sensing = dict(sensing or {})
    _refuse_unknown(sensing, frozenset(SENSING_DEFAULTS), "sensing")
    cfg = {**SENSING_DEFAULTS, **sensing}
    checked = {key: _checked("sensing", key, value) for key, value in cfg.items()}
    if checked["mode"] == "linear" and (problem := settings.filter_violation(checked["w_f"], Ts)):
        raise ValueError(f"sensing.w_f {problem}, got {cfg['w_f']!r}")
    return Sensing(checked.pop("mode"), Ts=Ts, seed=seed, **checked)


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
    Ts = _checked("scenario", "Ts", Ts)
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
    gains = {key: _checked("controller", key, cfg[key]) for key in (*CONTROLLER_DEFAULTS, "eps_s", "eps_sd")}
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
        delay_samples=int(_checked("controller", "delay_samples", cfg.get("delay_samples", 0))),
        sensing=make_sensing(sensing, Ts, seed),
    )
