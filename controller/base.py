"""The controller interface the co-simulation master calls once per sample.

A controller is any object with ``reset()`` and ``step(t, measured, reference)``. The master
(``cosim``) calls, at every sample ``t_k = k*Ts``:

1. ``reset()`` once before the first sample;
2. ``step(t_k, measured_k, reference_k)``, which returns a :class:`ControlOutput` whose ``u`` is
   held constant (zero-order hold) until the next sample.

``measured`` carries the bench's true outputs at ``t_k``; a controller's own sensing chain
(noise, quantisation, differentiator) turns them into what it uses. ``reference`` carries
``y_ref`` and its first three time derivatives.

To add a controller of your own, subclass :class:`Controller` and name it in a scenario as
``controller: {type: "my_module:MyController", params: {...}}`` (see ``docs/controllers.md``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple


class Measurement(NamedTuple):
    """The bench's true outputs at a sample (SI units)."""

    y: float  #: position (m)
    v: float  #: velocity (m/s)
    a: float  #: acceleration (m/s^2)
    p_P: float  #: chamber P pressure (Pa)
    p_N: float  #: chamber N pressure (Pa)


class Reference(NamedTuple):
    """The position reference and its exact time derivatives at a sample."""

    y: float  #: y_ref (m)
    dy: float  #: dy_ref/dt (m/s)
    ddy: float  #: d2y_ref/dt2 (m/s^2)
    dddy: float  #: d3y_ref/dt3 (m/s^3)


class ControlOutput(NamedTuple):
    """The command and the controller's internals at a sample (NaN where a law has none)."""

    u: float  #: command to the servodistributors (V)
    sigma: float = float("nan")  #: sliding variable, eq. (2) (m/s)
    sigma_dot: float = float("nan")  #: its time derivative (m/s^2)
    alpha: float = float("nan")  #: exponent of eq. (8)
    v_hat: float = float("nan")  #: velocity estimate (m/s)
    a_hat: float = float("nan")  #: acceleration estimate (m/s^2)


class Controller(ABC):
    """Base class of every controller the master can run.

    Subclasses implement :meth:`step`; :meth:`reset` returns the controller to its initial
    state (the master calls it once before the first sample, so one object can run twice).
    """

    #: Sampling period (s); the master checks it equals the scenario's macro step.
    Ts: float

    def reset(self) -> None:  # noqa: B027 - a stateless controller needs no reset
        """Return to the initial state."""

    def native(self) -> Any:
        """A compiled twin the master's C kernel may call instead of :meth:`step`, or ``None``
        (the default: the master calls :meth:`step`). A twin has ``function`` (the address of
        ``int step(void *state, double t, const double *measured, const double *reference,
        double *out)``), ``state``, ``begin_chunk(n)`` and ``write_back()``; see
        :class:`controller.compiled.NativeSlidingMode`, and it must give the same bits as ``step``."""
        return None

    @abstractmethod
    def step(self, t: float, measured: Measurement, reference: Reference) -> ControlOutput:
        """Compute the command held over ``[t, t + Ts)`` from the samples at ``t``."""
