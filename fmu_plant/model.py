"""A model as the FMU build sees it: a variable table plus CasADi functions of (x, u, p).

One :class:`ModelDefinition` is the single source for an FMU: its variable table generates
``modelDescription.xml``, the C value-reference table and the documentation page, and its CasADi
functions generate the C of the equations. The hand-written FMI wrapper only knows the shapes.

Functions every model provides (``x`` states, ``u`` inputs, ``p`` parameters in table order):

``rhs(x, u, p) -> dx``        the state derivative
``outputs(x, u, p) -> y``     outputs followed by calculated locals, in table order
``initial(p, u) -> x0``       the state at the end of initialisation
``h_lim(p) -> h``             the internal RK4 step limit
``limits(x, p) -> l``         each :class:`Limit`'s value, then lower, then upper bounds
``directional(x, u, p, sx, su) -> (d_dx, d_y)``  forward AD: the derivatives' and ``outputs``'
                              changes along the seed ``(sx, su)`` (FMI directional derivatives)

For Model Exchange (:attr:`ModelDefinition.model_exchange`) every state has a variable holding it
(:attr:`Variable.state`) and one holding its time derivative (:attr:`Variable.derivative`): an
output or local that is a row of ``outputs`` (the bench's ``y`` is a state, ``v`` its derivative),
or a local the wrapper reads from ``x`` or from ``rhs`` directly.

A :class:`Limit` bounds one variable after every step: a ``validity`` limit (outside it the
equations mean nothing) fails the step, a ``domain`` limit (the paper's operating domain) warns.

A model may name Integer parameters its ``selectors`` (the bench's ``flow_model`` and
``friction_model``): the build then generates, for each combination of their values, the functions
that depend on them with those values substituted (:meth:`ModelDefinition.specialised`), and the
wrapper calls the row of the selected values, so that no step evaluates the branches of the others.

``rk4_substep`` is classical RK4 on ``rhs``, except for the states a model moves by a closed form
(its ``stage_update``, the bench's LuGre bristle ``z``): at each RK4 stage and at the end of the
substep, such a state is computed from its value at the substep's start and the RK4 increment of
the other states over that stage, instead of from its own RK4 increment.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import casadi as ca

Causality = Literal["parameter", "input", "output", "local"]
Variability = Literal["constant", "fixed", "tunable", "continuous"]


@dataclass(frozen=True)
class Variable:
    """One variable of an FMU: FMI 2.0 attributes, start value, unit and meaning."""

    name: str
    causality: Causality
    variability: Variability
    start: float | int | None
    unit: str
    description: str
    type: Literal["Real", "Integer", "Enumeration"] = "Real"
    enum: dict[int, str] | None = None  # the values of an Integer or Enumeration parameter, named
    #: Allowed values of a Real parameter or input: ``minimum <= value <= maximum`` (``minimum <
    #: value`` with ``open_minimum``); FMI ``min``/``max``, enforced by the wrapper.
    minimum: float = -math.inf
    maximum: float = math.inf
    open_minimum: bool = False
    nominal: float | None = None  # FMI ``nominal`` of a Real; ``None``: ``|start|`` or 1
    state: str | None = None  # the variable is this state (Model Exchange)
    derivative: str | None = None  # the variable is this state's time derivative (Model Exchange)


LimitKind = Literal["validity", "domain"]


@dataclass(frozen=True)
class Limit:
    """A bound on one variable, checked by the wrapper after initialisation and after every step.

    ``lower <= value <= upper`` (``lower < value < upper`` with ``strict``); the bounds may depend
    on the parameters (``|y| < V0/S``). ``kind`` says what leaving it does: ``validity`` fails the
    step with ``fmi2Error``, ``domain`` logs one warning per side and goes on (docs/model.md §2.2).
    """

    name: str
    unit: str
    kind: LimitKind
    value: ca.SX
    lower: ca.SX | float
    upper: ca.SX | float
    strict: bool = False


class VariableTable:
    """The variable table by role: what :class:`ModelDefinition` and the hand-written models
    (:class:`fmu_plant.handwritten.HandWrittenModel`) both declare over their ``name`` and ``variables``."""

    name: str
    variables: tuple[Variable, ...]

    def _names(self, *causality: str, variability: tuple[str, ...] | None = None) -> tuple[str, ...]:
        return tuple(
            v.name
            for v in self.variables
            if v.causality in causality and (variability is None or v.variability in variability)
        )

    @property
    def inputs(self) -> tuple[str, ...]:
        return self._names("input")

    @property
    def parameters(self) -> tuple[str, ...]:
        """Parameters settable by the user (causality parameter), in table order = ``p``."""
        return self._names("parameter")

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.name} has no variable {name!r}")

    def defaults(self) -> dict[str, float]:
        """Default values of the parameters, by name."""
        return {n: float(self.variable(n).start) for n in self.parameters}  # type: ignore[arg-type]


@dataclass
class ModelDefinition(VariableTable):
    """Variable table and symbolic equations of one FMU."""

    name: str
    description: str
    variables: tuple[Variable, ...]
    states: tuple[str, ...]
    x: ca.SX
    u: ca.SX
    p: ca.SX
    rhs_expr: ca.SX
    outputs_expr: ca.SX
    initial_expr: ca.SX
    h_lim_expr: ca.SX
    limits_list: tuple[Limit, ...] = ()
    equations_rst: str = ""  # the equations in reStructuredText (the model module's docstring)
    extra_docs: dict[str, str] = field(default_factory=dict)  # more sections: title -> reStructuredText
    #: Integer parameters whose values (each one's ``enum``, a contiguous range) each get specialised
    #: C functions, one per combination; empty for a model with a single set of functions.
    selectors: tuple[str, ...] = ()
    #: ``stage_update(x0, increment, tau) -> x``: the state ``tau`` after the substep's start ``x0``
    #: given the RK4 increment ``increment`` over ``tau``; ``None`` is plain RK4, ``x0 + increment``.
    stage_update: Callable[[ca.SX, ca.SX, ca.SX], ca.SX] | None = None
    #: Whether the FMU offers Model Exchange too (then every state needs its two variables).
    model_exchange: bool = False

    # -- the variable table, by role (inputs, parameters, variable, defaults: VariableTable) ----
    @property
    def calculated(self) -> tuple[str, ...]:
        """Outputs, then continuous locals: the rows of ``outputs(x, u, p)``; a local that is only a
        state or a derivative (:attr:`state_locals`, :attr:`derivative_locals`) has no row."""
        bare = set(self.state_locals + self.derivative_locals)
        return self._names("output") + tuple(
            n for n in self._names("local", variability=("continuous",)) if n not in bare
        )

    @property
    def state_locals(self) -> tuple[str, ...]:
        """Locals the wrapper reads from the state vector ``x``."""
        return tuple(v.name for v in self.variables if v.causality == "local" and v.state and not v.derivative)

    @property
    def derivative_locals(self) -> tuple[str, ...]:
        """Locals the wrapper reads from ``rhs(x, u, p)``."""
        return tuple(v.name for v in self.variables if v.causality == "local" and v.derivative and not v.state)

    def state_variable(self, state: str) -> str:
        """The variable holding ``state`` (Model Exchange)."""
        return self._for_state(state, "state")

    def derivative_variable(self, state: str) -> str:
        """The variable holding the time derivative of ``state`` (Model Exchange)."""
        return self._for_state(state, "derivative")

    def _for_state(self, state: str, attribute: str) -> str:
        names = [v.name for v in self.variables if getattr(v, attribute) == state]
        if len(names) != 1:
            raise ValueError(f"{self.name}: the state {state} needs exactly one variable with {attribute}={state!r}, "
                             f"found {names}")
        return names[0]

    @property
    def constants(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.variability == "constant")

    def parameter_vector(self, overrides: dict[str, float] | None = None) -> list[float]:
        """``p`` in table order from the defaults and ``overrides`` (unknown names refused)."""
        values = self.defaults()
        for key, value in (overrides or {}).items():
            if key not in values:
                raise KeyError(f"{self.name} has no parameter {key!r}; known: {', '.join(values)}")
            values[key] = float(value)
        return [values[n] for n in self.parameters]

    # -- CasADi functions ---------------------------------------------------------------------
    @cached_property
    def rhs(self) -> ca.Function:
        return ca.Function("rhs", [self.x, self.u, self.p], [self.rhs_expr], ["x", "u", "p"], ["dx"])

    @cached_property
    def outputs(self) -> ca.Function:
        return ca.Function("outputs", [self.x, self.u, self.p], [self.outputs_expr], ["x", "u", "p"], ["y"])

    @cached_property
    def initial(self) -> ca.Function:
        return ca.Function("initial", [self.p, self.u], [self.initial_expr], ["p", "u"], ["x0"])

    @cached_property
    def h_lim(self) -> ca.Function:
        return ca.Function("h_lim", [self.p], [self.h_lim_expr], ["p"], ["h_lim"])

    @cached_property
    def limits(self) -> ca.Function:
        """``limits(x, p)``: the values of :attr:`limits_list`, then their lower, then upper bounds."""
        rows = self.limits_list
        out = ca.vertcat(*[lim.value for lim in rows], *[lim.lower for lim in rows], *[lim.upper for lim in rows])
        return ca.Function("limits", [self.x, self.p], [ca.SX(out)], ["x", "p"], ["l"])

    @cached_property
    def directional(self) -> ca.Function:
        """Forward-mode AD of ``(rhs, outputs)`` along the seed ``(sx, su)`` of states and inputs."""
        sx, su = ca.SX.sym("sx", self.x.numel()), ca.SX.sym("su", self.u.numel())
        known = ca.vertcat(self.x, self.u)
        seed = ca.vertcat(sx, su)
        d_dx = ca.jtimes(self.rhs_expr, known, seed)
        d_y = ca.jtimes(self.outputs_expr, known, seed)
        return ca.Function("directional", [self.x, self.u, self.p, sx, su], [d_dx, d_y],
                           ["x", "u", "p", "sx", "su"], ["d_dx", "d_y"])

    def check_model_exchange(self) -> None:
        """Refuse a Model Exchange table whose state or derivative variables are not exactly
        ``x[i]`` and ``rhs[i]`` (an ``outputs`` row must be the same CasADi expression)."""
        rows = {n: self.outputs_expr[i] for i, n in enumerate(self.calculated)}
        for i, state in enumerate(self.states):
            for name, target in ((self.state_variable(state), self.x[i]), (self.derivative_variable(state),
                                                                              self.rhs_expr[i])):
                if name in rows and not ca.is_equal(rows[name], target, 50):
                    raise ValueError(f"{self.name}: {name} is declared for state {state} but is another expression")

    def derivative_dependencies(self) -> dict[str, list[str]]:
        """For each state's derivative variable: the state variables and inputs it depends on."""
        sp = ca.jacobian(self.rhs_expr, ca.vertcat(self.x, self.u)).sparsity()
        knowns = [self.state_variable(s) for s in self.states] + list(self.inputs)
        return {
            self.derivative_variable(s): [knowns[j] for j in range(len(knowns)) if sp.has_nz(i, j)]
            for i, s in enumerate(self.states)
        }

    def initial_state_dependencies(self) -> dict[str, list[str]]:
        """At initialisation: for each state and derivative variable, the inputs and parameters it
        depends on (the derivatives evaluated at the initial state)."""
        der0 = ca.substitute(self.rhs_expr, self.x, self.initial_expr)
        known = ca.vertcat(self.u, self.p)
        names = self.inputs + self.parameters
        out: dict[str, list[str]] = {}
        for expr, variable in ((self.initial_expr, self.state_variable), (der0, self.derivative_variable)):
            sp = ca.jacobian(expr, known).sparsity()
            for i, s in enumerate(self.states):
                out[variable(s)] = [names[j] for j in range(len(names)) if sp.has_nz(i, j)]
        return out

    @cached_property
    def rk4_substep(self) -> ca.Function:
        """One classical RK4 step of length ``dt`` with inputs held (zero-order hold).

        The stage states and the result go through :attr:`stage_update`, which leaves them as RK4
        makes them except for the states the model moves by a closed form.
        """
        dt = ca.SX.sym("dt")
        f = self.rhs
        x0 = self.x
        update = self.stage_update or (lambda x, increment, tau: x + increment)
        k1 = f(x0, self.u, self.p)
        k2 = f(update(x0, dt / 2 * k1, dt / 2), self.u, self.p)
        k3 = f(update(x0, dt / 2 * k2, dt / 2), self.u, self.p)
        k4 = f(update(x0, dt * k3, dt), self.u, self.p)
        x_next = update(x0, dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), dt)
        return ca.Function(
            "rk4_substep", [self.x, self.u, self.p, dt], [x_next], ["x", "u", "p", "dt"], ["x_next"]
        )

    # -- specialisation on the selector parameters -----------------------------------------
    def selector_values(self, selector: str) -> tuple[int, ...]:
        """The values of one selector parameter, in increasing order."""
        v = self.variable(selector)
        if v.type != "Integer" or v.causality != "parameter" or not v.enum:
            raise ValueError(f"{self.name}: {selector!r} is not an Integer parameter with an enum")
        values = tuple(sorted(v.enum))
        if values != tuple(range(values[0], values[-1] + 1)):
            raise ValueError(f"{self.name}: the values of the selector {selector!r} must be contiguous")
        return values

    def variants(self) -> list[dict[str, int]]:
        """Every combination of the selectors' values, the last selector varying fastest (``[{}]``
        without selectors): the rows of the wrapper's function table, in order."""
        values = [self.selector_values(s) for s in self.selectors]
        return [dict(zip(self.selectors, combo, strict=True)) for combo in itertools.product(*values)]

    def selectors_of(self, name: str) -> tuple[str, ...]:
        """The selectors the CasADi function ``name`` (e.g. ``"rk4_substep"``) depends on, in order."""
        fn: ca.Function = getattr(self, name)
        sym_in = fn.sx_in()
        outs = fn.call(sym_in)
        return tuple(
            s for s in self.selectors if any(ca.depends_on(out, self._selector_in(fn, sym_in, s)) for out in outs)
        )

    def specialised(self, name: str, values: dict[str, int]) -> ca.Function:
        """The CasADi function ``name`` with the selector parameters in ``values`` replaced by constants.

        Same inputs (the selectors' entries of ``p`` are ignored), same outputs. CasADi folds the
        constants while substituting: ``if_else(flow_model >= 0.5, iso, poly)`` becomes ``iso`` or
        ``poly``, the other branch disappears, and the kept branch's operations are unchanged.
        """
        fn: ca.Function = getattr(self, name)
        sym_in = fn.sx_in()
        selected = [self._selector_in(fn, sym_in, s) for s in values]
        constants = [ca.SX(float(v)) for v in values.values()]
        outs = ca.substitute(fn.call(sym_in), selected, constants)
        return ca.Function(fn.name(), sym_in, outs, fn.name_in(), fn.name_out())

    def _selector_in(self, fn: ca.Function, sym_in: list[ca.SX], selector: str) -> ca.SX:
        """The entry of ``selector`` in the input ``p`` among the symbolic inputs ``sym_in`` of ``fn``."""
        return sym_in[fn.name_in().index("p")][self.parameters.index(selector)]

    def output_dependencies(self) -> dict[str, list[str]]:
        """Exact direct feedthrough: for each output, the inputs it depends on (Jacobian sparsity)."""
        jac = ca.jacobian(self.outputs_expr, self.u)
        sp = jac.sparsity()
        deps: dict[str, list[str]] = {}
        for i, name in enumerate(self.calculated):
            deps[name] = [self.inputs[j] for j in range(len(self.inputs)) if sp.has_nz(i, j)]
        return deps

    def initial_dependencies(self) -> dict[str, list[str]]:
        """For each calculated variable at initialisation: the parameters and inputs it depends on."""
        y0 = ca.substitute(self.outputs_expr, self.x, self.initial_expr)
        known = ca.vertcat(self.u, self.p)
        names = self.inputs + self.parameters
        sp = ca.jacobian(y0, known).sparsity()
        return {
            name: [names[j] for j in range(len(names)) if sp.has_nz(i, j)]
            for i, name in enumerate(self.calculated)
        }


def symbols(names: tuple[str, ...] | list[str]) -> tuple[ca.SX, dict[str, ca.SX]]:
    """A column of CasADi symbols named ``names`` and a dict to reach each by name."""
    vec = ca.vertcat(*[ca.SX.sym(n) for n in names]) if names else ca.SX(0, 1)
    return vec, {n: vec[i] for i, n in enumerate(names)}
