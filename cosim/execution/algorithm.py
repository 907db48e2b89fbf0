"""The co-simulation algorithm: which slave steps when, and which inputs see which outputs.

This module is the one place that says it (docs/model.md §5). :func:`step_plan` writes one macro
step as a list of operations, computed once per run; both steppers carry it out as written: the
Python reference loop (:class:`cosim.execution.stepper.PythonStepper`) and the C kernel
(:class:`cosim.execution.kernel.KernelStepper`, ``cosim/execution/c/kernel.c``), so the two give
the same FMI calls with the same values, in the same order.

The operations of macro step ``k``, from ``t_k`` to ``t_{k+1}`` (``h`` its size):

``CONTROL``
    the controller reads its measurements (the plant's outputs on the bus, at ``t_k``) and the
    reference at ``t_k``, and writes its outputs onto the bus, held over the step (zero-order
    hold). It reads no source, so it may come first.
``SOURCES``
    each source (a signal given per sample, such as ``F_ref``) is put on the bus at ``t_k``.
``RECORD``
    the bus is recorded as the row of ``t_k`` (what observers see; the inputs each slave is given
    follow it in the row).
``SET i``
    slave ``i`` is given its inputs from the bus as it is at that moment (``fmi2SetReal``).
``STEP i``
    slave ``i`` steps from ``t_k`` to ``t_{k+1}`` (``fmi2DoStep(t_k, h)``).
``GET i``
    slave ``i``'s outputs are read onto the bus (``fmi2GetReal``).

Gauss-Seidel (the default), the slaves in the order they were added::

    CONTROL, SOURCES, RECORD, then for each slave: SET i, STEP i, GET i

a slave later in the order sees the outputs an earlier one produced in this step (the bench is
given ``u_load(t_{k+1})``). Jacobi::

    CONTROL, SOURCES, then for each slave: SET i, GET i (its outputs at t_k, direct feedthrough
    resolved in order), RECORD, then every STEP i, then every GET i

every slave sees values at ``t_k`` only (the bench is given ``u_load(t_k)``).

"Each slave" is in the run's *sequence*: the order the slaves were added (a scenario's, an SSP
exported by this project), or one computed from the system's graph (:func:`sequence`: every
slave after the slaves that feed an input its outputs depend on directly). Under Jacobi a slave
whose inputs were set before a slave feeding them resolved an output with direct feedthrough is
given its inputs once more after ``RECORD`` (``again``), so that it steps on the values of the
row: every row is consistent, and so is the last one (:meth:`Master.run
<cosim.execution.master.Master.run>` resolves the direct feedthrough of ``t_N`` the same way).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

Order = Literal["gauss-seidel", "jacobi"]
ORDERS: tuple[Order, ...] = ("gauss-seidel", "jacobi")

#: The operations' codes, shared with ``cosim/execution/c/kernel.c`` (``enum cosim_op_code``).
CONTROL, SOURCES, RECORD, SET, STEP, GET = range(6)
OP_NAMES = ("CONTROL", "SOURCES", "RECORD", "SET", "STEP", "GET")


class Op(NamedTuple):
    """One operation of a macro step: its code and the slave it acts on (``-1``: none)."""

    code: int
    slave: int = -1

    def __repr__(self) -> str:
        return OP_NAMES[self.code] + (f" {self.slave}" if self.slave >= 0 else "")


def step_plan(order: Order, n_slaves: int, sequence: Sequence[int] | None = None,
              again: Sequence[int] = ()) -> tuple[Op, ...]:
    """The operations of one macro step under ``order`` for ``n_slaves`` slaves taken in
    ``sequence`` (default: ``0 .. n_slaves-1``); under Jacobi, ``again``: the slaves given their
    inputs once more after ``RECORD`` (module doc)."""
    slaves = tuple(range(n_slaves)) if sequence is None else tuple(sequence)
    if sorted(slaves) != list(range(n_slaves)):
        raise ValueError(f"sequence {list(slaves)} is not an order of the {n_slaves} slaves")
    head = [Op(CONTROL), Op(SOURCES)]
    if order == "gauss-seidel":
        return (*head, Op(RECORD), *(op for i in slaves for op in (Op(SET, i), Op(STEP, i), Op(GET, i))))
    if order == "jacobi":
        return (*head, *(op for i in slaves for op in (Op(SET, i), Op(GET, i))), Op(RECORD),
                *(Op(SET, i) for i in slaves if i in again), *(Op(STEP, i) for i in slaves),
                *(Op(GET, i) for i in slaves))
    raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', not {order!r}")


def sequence(names: Sequence[str], needs: dict[str, set[str]], prefers: dict[str, set[str]]) -> list[str]:
    """An order of the components ``names`` (given in file order) for stepping: each after the
    components it ``needs`` before it (it has an output that depends directly on an input they
    feed: its outputs at ``t_{k+1}`` are then computed from theirs at ``t_{k+1}``), and, where
    that leaves a choice, after those it ``prefers`` before it (any other connection into it:
    Gauss-Seidel gives it their newer values); the file order decides the rest. ``needs`` must
    have no cycle among components that is not broken by file order: a cycle of ``prefers``
    alone is broken at the first component in the file that needs nothing not yet placed."""
    placed: list[str] = []
    left = list(names)
    while left:
        free = [n for n in left if not (needs.get(n, set()) | prefers.get(n, set())) - set(placed)]
        if not free:  # a cycle of connections: drop the preferences, keep the needs
            free = [n for n in left if not needs.get(n, set()) - set(placed)] or left
        placed.append(free[0])
        left.remove(free[0])
    return placed


def step_times(t0: float, h: float, nanosecond_grid: bool):
    """``k -> (t_k, size of step k)``: ``t_k = t0 + k*h`` from the integer ``k`` (no sum that
    drifts), or libcosim's whole nanoseconds, ``t_k = (t0_ns + k*h_ns)/1e9`` and the size
    ``t_{k+1} - t_k`` (which varies in its last bits). The C kernel computes the same (``time_of``)."""
    if not nanosecond_grid:
        return lambda k: (t0 + k * h, h)
    t0_ns, h_ns = round(t0 * 1e9), round(h * 1e9)
    return lambda k: ((t0_ns + k * h_ns) / 1e9, (t0_ns + (k + 1) * h_ns) / 1e9 - (t0_ns + k * h_ns) / 1e9)
