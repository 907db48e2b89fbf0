"""Position and load-force references with their exact time derivatives (docs/model.md §5).

The paper's position reference (section IV)::

    y_ref = 0.04 sin(0.15 pi t + pi)   for  0 <= t < 20 s
    y_ref = 0                          for 20 <= t < 40 s
    y_ref = 0.04 sin(0.3 pi t)         for 40 <= t <= 60 s

Its velocity jumps at 20 s and 40 s: that is the paper's reference, kept as it is. The load
reference is ``F_ref = 500 sin(0.34 pi t)`` N. Frequencies are given in Hz here
(0.15 pi rad/s = 0.075 Hz, 0.34 pi rad/s = 0.17 Hz).

References are evaluated for a whole run at once on the sample times ``t_k = k*h``, with the
portable sine of :mod:`fmu_plant.portable` (NumPy's vector sine differs between CPUs in the last
bit), by the operations of ``PaperReference.fmu`` in their order: the same bits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fmu_plant import portable
from fmu_plant.physics import Parameter

#: The load reference ``F_ref = F_offset + F_amplitude sin(2 pi F_frequency t + F_phase)``, the
#: paper's ``500 sin(0.34 pi t)`` N (0.17 Hz) by default: the scenario's ``load`` (``amplitude``,
#: ``frequency``, ``phase``, ``offset``) and ``PaperReference.fmu``'s parameters.
LOAD_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("F_amplitude", 500.0, "N", "amplitude of F_ref"),
    Parameter("F_frequency", 0.17, "Hz", "frequency of F_ref", 0.0),
    Parameter("F_phase", 0.0, "rad", "phase of F_ref"),
    Parameter("F_offset", 0.0, "N", "offset of F_ref"),
)
#: The defaults by name.
LOAD_DEFAULTS = {p.name: p.value for p in LOAD_PARAMETERS}


@dataclass(frozen=True)
class SineSegment:
    """``offset + amplitude*sin(2 pi frequency t + phase)`` on ``[start, end)`` (s, m or N, Hz, rad)."""

    start: float
    end: float
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    offset: float = 0.0

    def derivatives(self, t: np.ndarray, order: int) -> list[np.ndarray]:
        """The segment and its first ``order`` time derivatives at ``t``."""
        w = 2.0 * np.pi * self.frequency
        arg = w * t + self.phase
        out = []
        for n in range(order + 1):
            # d^n/dt^n sin(arg) = w^n sin(arg + n pi/2)
            value = self.amplitude * portable.ipow(w, n) * portable.sin(arg + n * np.pi / 2.0)
            if n == 0:
                value = value + self.offset
            out.append(value)
        return out


@dataclass(frozen=True)
class PiecewiseSine:
    """A signal made of sine segments; outside every segment it is 0."""

    segments: tuple[SineSegment, ...]

    def evaluate(self, t: np.ndarray, order: int = 3) -> np.ndarray:
        """Array of shape ``(order + 1, len(t))``: the signal and its derivatives at ``t``."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((order + 1, t.size))
        for seg in self.segments:
            mask = (t >= seg.start) & (t < seg.end)
            if np.any(mask):
                out[:, mask] = np.asarray(seg.derivatives(t[mask], order))
        return out


def paper_position_reference(duration: float = 60.0) -> PiecewiseSine:
    """The paper's ``y_ref`` (section IV); the last segment is closed at ``t = 60`` s."""
    return PiecewiseSine(
        (
            SineSegment(0.0, 20.0, amplitude=0.04, frequency=0.075, phase=np.pi),
            SineSegment(20.0, 40.0),
            SineSegment(40.0, max(duration, 60.0) + 1.0, amplitude=0.04, frequency=0.15),
        )
    )


def sine_reference(amplitude: float, frequency: float, phase: float = 0.0, offset: float = 0.0) -> PiecewiseSine:
    """A single sine for all ``t >= 0``."""
    return PiecewiseSine((SineSegment(0.0, np.inf, amplitude, frequency, phase, offset),))


def constant_reference(value: float) -> PiecewiseSine:
    """A constant for all ``t >= 0``."""
    return PiecewiseSine((SineSegment(0.0, np.inf, offset=value),))


Chunks = Callable[[int, int], np.ndarray]
"""Samples ``k0 .. k1-1`` of a signal given per sample: ``f(k0, k1)`` returns them as an array."""


def sampled(signal: PiecewiseSine, step: float, order: int) -> Chunks:
    """The signal (and ``order`` derivatives) at ``t_k = k*step``, computed chunk by chunk.

    Evaluating one chunk at a time keeps memory flat in the run length; the values are the same,
    element by element, as evaluating the whole run at once. The last chunk is kept, since the
    master (for the controller) and the recorder (for the trace) ask for the same one in turn;
    the array returned is read-only, so that sharing it is safe.
    """
    last: dict[tuple[int, int], np.ndarray] = {}

    def chunk(k0: int, k1: int) -> np.ndarray:
        if (k0, k1) not in last:
            values = signal.evaluate(np.arange(k0, k1) * step, order)
            values = values[0] if order == 0 else values
            values.flags.writeable = False
            last.clear()
            last[(k0, k1)] = values
        return last[(k0, k1)]

    return chunk


def as_chunks(values: np.ndarray | Chunks) -> Chunks:
    """Chunks of a signal given as an array (samples along the last axis) or as chunks already."""
    if callable(values):
        return values
    array = np.asarray(values, dtype=float)
    return lambda k0, k1: array[..., k0:k1]
