"""SSP 1.0 systems: the paper experiment exported as one, and any SSP of FMI 2.0 CS FMUs run.

:func:`export_ssp` writes a scenario as an SSP 1.0 archive: ``SystemStructure.ssd`` with four
components (the controller, the load PID, the bench and the references, in that order), their
connections (docs/model.md §5) and the scenario's parameter values bound inline, and the four FMUs
under ``resources/``. The master's settings (step, order) go into an annotation of the default
experiment (``org.pneumatic-cosim.master``); other tools ignore it.

:func:`run_ssp` runs any SSP whose components are FMI 2.0 Co-Simulation FMUs with the project's
master and its C kernel (:mod:`cosim.execution.master`): components in the order of the file,
Gauss-Seidel or Jacobi, every connection a copy of a Real output into a Real input, the bound
parameters set before initialisation. Into its output folder, a
:class:`~cosim.execution.folder.RunFolder` as a scenario run's (locked, ``metrics.json`` on every
ending), it streams ``trace.csv`` (:class:`SSPRecorder`), one row per communication point
``t_0 .. t_N`` of every connected output as it is on the bus at that time, and writes
``metrics.json`` (docs/model.md §5's metrics when the system has a ``controller.u`` wired into a
bench ``u``, a ``y`` and a ``y_ref``).

Why the exported order reproduces the native run bit for bit: the controller FMU samples its
inputs when it steps (or when they are set, for the direct feedthrough) and holds its command
over the step (``fmu_plant/c/fmi2_sampled_wrapper.c``). With Gauss-Seidel the controller steps
first on the bus at ``t_k``, the PID sees ``F_ref(t_k)`` because the references step last, and
the bench sees the PID's ``u_load(t_{k+1})``: the native master's order. With Jacobi every
component reads the bus at ``t_k`` after the direct feedthrough is resolved in order. In the
trace, a Gauss-Seidel row ``t_k`` holds the command applied over ``[t_{k-1}, t_k)`` (the bus
before the controller steps); the metrics take the command each step applied, in both orders.

libcosim's step semantics, for comparison (docs/model.md §5): Jacobi with the bench first in the
file (``component_order``), the inputs set in initialisation mode (``exchange_in_initialization``)
and time in whole nanoseconds (``nanosecond_grid``); it ignores Enumeration variables, which
``integer_enumerations`` declares as Integers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import math
import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy import read_model_description

from controller.compiled import MODE_CODES, POLICY_CODES, supports
from controller.fmus import MEASURED, NOMINAL_KEYS, REFERENCE
from controller.laws import Continuous

from ..fmus import build_all
from ..scenario import Scenario
from .algorithm import step_times
from .calls import CONTROLLER, DO_STEP, GET_REAL, SET_REAL
from .folder import RunFolder
from .master import Interrupted, Master
from .recorder import MetricSums, TraceError, TraceWriter
from .run import make_controller
from .signals import StopSignals, hold_for_test
from .slaves import DirectFMUSlave, SlaveError
from .supervise import Death, run_supervised

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
MASTER_ANNOTATION = "org.pneumatic-cosim.master"
MASTER_NS = "https://github.com/pneumatic-cosim/ssp-master"
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: an archive unpacking to more than this is refused before it is unpacked (a zip bomb); this
#: project's four FMUs unpack to about 1 MB
MAX_UNPACKED_BYTES = 1 << 30


class SSPError(ValueError):
    """A refused SSP file or scenario; the message is one line naming the file and the element."""


# ----------------------------------------------------------------------------------------------
# Export
# ----------------------------------------------------------------------------------------------


@dataclass
class Component:
    """One FMU of a system: its name, its FMU, its bound parameters (FMI name -> value)."""

    name: str
    fmu: Path
    parameters: dict[str, float | int] = field(default_factory=dict)


def controller_parameters(scenario: Scenario) -> dict[str, float | int]:
    """The ``SlidingModeController`` FMU's parameters for the scenario's controller: read from the
    Python controller the native run builds, so that both compute with the same numbers."""
    c = make_controller(scenario)
    if not hasattr(c, "policy") or not supports(c):
        raise SSPError(f"{scenario.name}: controller: only the built-in sliding-mode laws have an FMU")
    s, nominal, policy = c.sensing, c.nominal, c.policy
    d = s.differentiator
    values: dict[str, float | int] = {
        "type": POLICY_CODES[type(policy)], "k1": c.k1, "k2": c.k2, "lam": c.lam, "u_max": c.u_max,
        "Ts": c.Ts, "sensing": MODE_CODES[s.mode], "L": s.L, "order": s.order, "filter": s.filter,
        "taylor": int(getattr(d, "taylor", True)), "w_f": s.w_f, "y_noise": s.y_noise, "y_quant": s.y_quant,
        "p_noise": s.p_noise, "p_quant": s.p_quant, "seed": s.seed, "delay_samples": c.delay_samples,
    }
    if hasattr(policy, "eps_s"):
        values["eps_s"], values["eps_sd"] = policy.eps_s, policy.eps_sd
    if isinstance(policy, Continuous):
        values["k_alpha"] = policy.k_alpha
    for key in NOMINAL_KEYS:
        values[f"nominal_{key}"] = float(nominal.params[key])
    return values


def scenario_components(scenario: Scenario, fmus: dict[str, Path]) -> tuple[list[Component], list[tuple[str, ...]]]:
    """The components, in the stepping order, and the connections ``(from, output, to, input)``."""
    if scenario.reference.kind != "paper":
        raise SSPError(f"{scenario.name}: reference.kind: the SSP export has the paper's reference only "
                       f"(PaperReference.fmu), not {scenario.reference.kind!r}")
    load = scenario.load
    reference: dict[str, float | int] = {}
    if load.kind == "sine":
        reference = {"F_amplitude": load.amplitude, "F_frequency": load.frequency, "F_phase": load.phase,
                     "F_offset": load.offset}
    elif load.kind == "constant":
        reference = {"F_amplitude": 0.0, "F_frequency": 0.0, "F_phase": 0.0, "F_offset": load.offset}
    bench = {k: (int(v) if k == "flow_model" else v) for k, v in scenario.bench.items()}
    components = [Component("controller", fmus["SlidingModeController"], controller_parameters(scenario))]
    connections = [("bench", n, "controller", n) for n in MEASURED]
    connections += [("reference", n, "controller", n) for n in REFERENCE]
    connections.append(("controller", "u", "bench", "u"))
    if load.kind != "none":
        components.append(Component("load_pid", fmus["LoadForcePID"], dict(load.pid)))
        connections += [("reference", "F_ref", "load_pid", "F_ref"), ("bench", "F_ext", "load_pid", "F_meas"),
                        ("load_pid", "u_load", "bench", "u_load")]
    components += [Component("bench", fmus["ElectropneumaticBench"], bench),
                   Component("reference", fmus["PaperReference"], reference)]
    return components, connections


def _variables(fmu: Path) -> dict[str, Any]:
    return {v.name: v for v in read_model_description(str(fmu)).modelVariables}


def _value(var: Any, value: float | int) -> str:
    if var.type in ("Integer", "Enumeration"):
        return f'<ssv:Integer value="{int(value)}"/>'
    return f'<ssv:Real value="{float(value)!r}"/>'


def ssd_text(name: str, components: list[Component], connections: list[tuple[str, ...]], duration: float,
             step: float, order: str) -> str:
    """``SystemStructure.ssd`` of the system (SSP 1.0)."""
    used = {(a, o) for a, o, _, _ in connections} | {(b, i) for _, _, b, i in connections}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssd:SystemStructureDescription xmlns:ssd="{NS["ssd"]}" xmlns:ssc="{NS["ssc"]}" '
        f'xmlns:ssv="{NS["ssv"]}" version="1.0" name={quoteattr(name)} generationTool="pneumatic-cosim">',
        f"  <ssd:System name={quoteattr(name)}>",
        "    <ssd:Elements>",
    ]
    for comp in components:
        variables = _variables(comp.fmu)
        lines.append(f'      <ssd:Component name={quoteattr(comp.name)} type="{FMU_TYPE}" '
                     f'source="resources/{comp.fmu.name}">')
        lines.append("        <ssd:Connectors>")
        for var in variables.values():
            if (comp.name, var.name) in used:
                lines.append(f'          <ssd:Connector name={quoteattr(var.name)} kind="{var.causality}">'
                             "<ssc:Real/></ssd:Connector>")
        for key in comp.parameters:
            tag = "Integer" if variables[key].type in ("Integer", "Enumeration") else "Real"
            lines.append(f'          <ssd:Connector name={quoteattr(key)} kind="parameter"><ssc:{tag}/>'
                         "</ssd:Connector>")
        lines.append("        </ssd:Connectors>")
        if comp.parameters:
            lines += ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
                      "            <ssd:ParameterValues>",
                      f'              <ssv:ParameterSet version="1.0" name={quoteattr(comp.name)}>',
                      "                <ssv:Parameters>"]
            for key, value in comp.parameters.items():
                if key not in variables or variables[key].causality != "parameter":
                    raise SSPError(f"{comp.fmu.name} has no parameter {key!r}")
                lines.append(f"                  <ssv:Parameter name={quoteattr(key)}>{_value(variables[key], value)}"
                             "</ssv:Parameter>")
            lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
                      "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
                      "        </ssd:ParameterBindings>"]
        lines.append("      </ssd:Component>")
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    lines += [f'      <ssd:Connection startElement="{a}" startConnector="{o}" endElement="{b}" endConnector="{i}"/>'
              for a, o, b, i in connections]
    lines += [
        "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{duration!r}">',
        "    <ssd:Annotations>",
        f'      <ssc:Annotation type="{MASTER_ANNOTATION}">',
        f'        <master xmlns="{MASTER_NS}" step="{step!r}" order="{order}"/>',
        "      </ssc:Annotation>",
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
        "</ssd:SystemStructureDescription>",
        "",
    ]
    return "\n".join(lines)


def enumerations_as_integers(fmu: Path) -> bytes:
    """The FMU ``fmu`` (its bytes) with every Enumeration variable declared an Integer of the same
    range and start, for tools that drop Enumeration variables (libcosim ignores them and their
    SSP parameter bindings, so the FMU would run on its defaults). FMI 2.0 reads and sets an
    Enumeration with ``fmi2GetInteger``/``fmi2SetInteger``, so the binary, and the GUID it checks,
    stay as they are; the unused type definitions are dropped."""
    with zipfile.ZipFile(fmu) as zf:
        entries = {info: zf.read(info) for info in zf.infolist()}
    info = next(i for i in entries if i.filename == "modelDescription.xml")
    root = ET.fromstring(entries[info], parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    types = {s.get("name"): [int(item.get("value")) for item in s.iterfind("Enumeration/Item")]
             for s in root.iterfind("TypeDefinitions/SimpleType")}
    for var in root.iterfind("ModelVariables/ScalarVariable"):
        enum = var.find("Enumeration")
        if enum is not None:
            values = types[enum.get("declaredType")]
            enum.tag = "Integer"
            start = enum.get("start")
            enum.attrib.clear()
            enum.attrib.update({"min": str(min(values)), "max": str(max(values))})
            if start is not None:
                enum.set("start", start)
    definitions = root.find("TypeDefinitions")
    if definitions is not None:
        for s in list(definitions):
            if s.find("Enumeration") is not None:
                definitions.remove(s)
        if not len(definitions):
            root.remove(definitions)
    entries[info] = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for entry, data in entries.items():
            zf.writestr(entry, data)
    return buffer.getvalue()


def export_ssp(scenario: Scenario, out: str | Path, fmus: dict[str, Path] | None = None,
               component_order: list[str] | None = None, integer_enumerations: bool = False) -> Path:
    """Write ``scenario`` as the SSP 1.0 archive ``out`` (written whole, then moved into place).

    ``component_order`` changes the order of the components in the file (the default is the one
    that reproduces the native run); with the bench first, this project's Jacobi steps as
    libcosim's fixed-step algorithm does (every input the output of the step before).
    ``integer_enumerations``: the FMUs in the archive declare their Enumeration parameters as
    Integers (:func:`enumerations_as_integers`), so that libcosim applies their bindings.
    """
    out = Path(out)
    fmus = fmus or build_all()
    components, connections = scenario_components(scenario, fmus)
    if component_order is not None:
        by_name = {c.name: c for c in components}
        if sorted(component_order) != sorted(by_name):
            raise SSPError(f"component_order must name {', '.join(by_name)} once each")
        components = [by_name[n] for n in component_order]
    text = ssd_text(scenario.name, components, connections, scenario.duration, scenario.step, scenario.master.order)
    tmp = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".part")
        os.close(fd)
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", text)
            for comp in components:
                if integer_enumerations:
                    zf.writestr(f"resources/{comp.fmu.name}", enumerations_as_integers(comp.fmu))
                else:
                    zf.write(comp.fmu, f"resources/{comp.fmu.name}")
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except OSError as exc:  # a read-only or full disk, a folder named out, a file above it
        raise SSPError(f"--out {out}: cannot write the archive: {exc.strerror or exc}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return out


# ----------------------------------------------------------------------------------------------
# Reading and running
# ----------------------------------------------------------------------------------------------


@dataclass
class System:
    """An SSP read: components in file order, connections, the default experiment and master."""

    name: str
    components: list[Component]
    connections: list[tuple[str, str, str, str]]
    duration: float | None
    step: float | None
    order: str
    start_time: float = 0.0


def read_ssd(ssd: Path, root: Path) -> System:
    """Read ``SystemStructure.ssd`` (FMUs relative to ``root``); :class:`SSPError` names what is wrong."""
    where = ssd.name
    try:
        doc = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise SSPError(f"{where}: not XML: {exc}") from None
    if doc.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise SSPError(f"{where}: the root element is not ssd:SystemStructureDescription")
    system = doc.find("ssd:System", NS)
    if system is None:
        raise SSPError(f"{where}: no ssd:System")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise SSPError(f"{where}: nested systems are not supported")
    components = []
    for el in system.findall("ssd:Elements/ssd:Component", NS):
        name = el.get("name", "")
        if el.get("type", FMU_TYPE) != FMU_TYPE:
            raise SSPError(f"{where}: component {name!r}: type {el.get('type')!r} is not an FMU")
        source = el.get("source", "")
        fmu = (root / source).resolve()
        if not source or root.resolve() not in fmu.parents or not fmu.is_file():
            raise SSPError(f"{where}: component {name!r}: source {source!r} is not a file inside the archive")
        params: dict[str, float | int] = {}
        for p in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if p.get("source"):
                raise SSPError(f"{where}: component {name!r}: parameter files (.ssv) are not supported, "
                               "only inline ssd:ParameterValues")
            for par in p.findall("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
                value = next(iter(par), None)
                kind = value.tag.split("}")[-1] if value is not None else "nothing"
                if kind not in ("Real", "Integer", "Enumeration"):
                    raise SSPError(f"{where}: component {name!r}: parameter {par.get('name')!r}: {kind} values "
                                   "are not supported")
                try:
                    params[par.get("name", "")] = (float if kind == "Real" else int)(value.get("value", ""))
                except ValueError:
                    raise SSPError(f"{where}: component {name!r}: parameter {par.get('name')!r}: "
                                   f"{value.get('value')!r} is not a number") from None
        if any(c.name == name for c in components):
            raise SSPError(f"{where}: two components are named {name!r}")
        components.append(Component(name, fmu, params))
    if not components:
        raise SSPError(f"{where}: the system has no components")
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        if c.find("ssc:LinearTransformation", NS) is not None or c.find("ssc:MapTransformation", NS) is not None:
            raise SSPError(f"{where}: connection to {c.get('endElement')}.{c.get('endConnector')}: "
                           "transformations are not supported")
        if not c.get("startElement") or not c.get("endElement"):
            raise SSPError(f"{where}: a connection to or from the system's own connectors is not supported")
        connections.append((c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector")))
    experiment = doc.find("ssd:DefaultExperiment", NS)
    duration = step = None
    start = 0.0
    order = "gauss-seidel"
    if experiment is not None:
        start = _number(experiment, "startTime", where, "0")
        if experiment.get("stopTime") is not None:
            stop = _number(experiment, "stopTime", where)
            if not stop > start:
                raise SSPError(f"{where}: ssd:DefaultExperiment: stopTime {stop!r} must be after startTime {start!r}")
            duration = stop - start
        master = experiment.find(f"ssd:Annotations/ssc:Annotation[@type='{MASTER_ANNOTATION}']/{{{MASTER_NS}}}master",
                                 NS)
        if master is not None:
            step = _number(master, "step", where) if master.get("step") else None
            if step is not None and not step > 0:
                raise SSPError(f"{where}: the master annotation's step must be > 0 s (got {step!r})")
            order = master.get("order", order)
            if order not in ORDERS:
                raise SSPError(f"{where}: the master annotation's order must be one of {', '.join(ORDERS)} "
                               f"(got {order!r})")
    return System(doc.get("name", ssd.parent.name), components, connections, duration, step, order, start)


#: The stepping orders of docs/model.md §5.
ORDERS = ("gauss-seidel", "jacobi")
#: Macro steps a run may have at most, as a scenario's (cosim.scenario.steps_problem).
MAX_STEPS = 10**10


def _number(element: ET.Element, attribute: str, where: str, default: str | None = None) -> float:
    """The finite number ``element``'s ``attribute`` holds; :class:`SSPError` naming it otherwise."""
    text = element.get(attribute, default)
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise SSPError(f"{where}: {element.tag.split('}')[-1]} {attribute}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise SSPError(f"{where}: {element.tag.split('}')[-1]} {attribute}: must be finite (got {text!r})")
    return value


@dataclass
class SSPResult:
    """What :func:`run_ssp` produced; ``status`` is ``ok``, ``failed`` or ``interrupted``."""

    trace: dict[str, np.ndarray]
    metrics: dict[str, Any]
    status: str
    error: str | None = None
    signal: int | None = None  #: the signal that interrupted the run, if one did

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class SSPRecorder:
    """Observer of an SSP run: its trace streamed to a file (and kept in memory if asked), one row
    per communication point ``t_0 .. t_N`` of every signal as it is on the bus at that time, and
    docs/model.md §5's metrics folded chunk by chunk, when the system has the signals: the command
    as the bench applied it (``bench.u``), ``e = bench.y - reference.y_ref`` at ``t_k``, the
    controller's ``alpha`` of step k (under Gauss-Seidel the bus at ``t_k`` holds the previous
    step's outputs, so step k's ``alpha`` is the next row's: each chunk waits for the next one's
    first row). Memory is flat in the run length unless the trace is kept."""

    def __init__(self, signals: list[str], applied: list[str], order: str, step: float, nanosecond_grid: bool,
                 path: Path | None = None, keep: bool = True, start_time: float = 0.0) -> None:
        self.signals, self.order, self.step, self.start_time = signals, order, step, start_time
        self.h_ns = round(step * 1e9) if nanosecond_grid else None
        self.keep = keep
        needed = ("controller.u", "bench.y", "reference.y_ref")
        self.paper = all(n in signals for n in needed) and "bench.u" in applied
        if self.paper:
            self._u = applied.index("bench.u")
            self._y, self._y_ref = signals.index("bench.y"), signals.index("reference.y_ref")
            self._alpha = signals.index("controller.alpha") if "controller.alpha" in signals else None
        self.sums = MetricSums()
        self.rows = 0  # rows observed (the steps done)
        self._pending: tuple[int, np.ndarray, np.ndarray, np.ndarray | None] | None = None  # chunk, u, e, alpha
        self._chunk = -1  # the chunks observed, counted from 0
        #: the sums through each recent chunk, once folded: those of the rows in the file when writing it failed
        self._through: dict[int, MetricSums] = {}
        self._chunks: list[np.ndarray] = []
        self.writer = TraceWriter(path, ("time", *signals), name="trace.csv") if path is not None else None

    def _time(self, k0: int, n: int) -> np.ndarray:
        k = np.arange(k0, k0 + n)  # t_k = t_0 + k h, the master's time (the default experiment's startTime)
        return self.start_time + (k * self.h_ns / 1e9 if self.h_ns is not None else k * self.step)

    def _append(self, bus: np.ndarray) -> None:
        """Rows of the trace: the bus at each point, its time first (tagged with their chunk)."""
        n = bus.shape[0]
        if self.keep:
            self._chunks.append(bus.copy())
        if self.writer is not None and n:
            self.writer.append([self._time(self.rows, n), *(np.ascontiguousarray(bus[:, j])
                                                            for j in range(bus.shape[1]))], tag=self._chunk)

    def observe_rows(self, rows: np.ndarray, n_bus: int) -> None:
        bus, inputs = rows[:, :n_bus], rows[:, n_bus:]
        if not rows.shape[0]:
            return
        self._chunk += 1
        self._append(bus)
        self.rows += rows.shape[0]
        if not self.paper:
            return
        alpha = None if self._alpha is None else np.ascontiguousarray(bus[:, self._alpha])
        self._fold_pending(alpha[0] if alpha is not None else np.nan)
        u = np.ascontiguousarray(inputs[:, self._u])
        e = np.ascontiguousarray(bus[:, self._y] - bus[:, self._y_ref])
        self._pending = (self._chunk, u, e, alpha)

    def _fold_pending(self, next_alpha: float) -> None:
        """Fold the chunk that waited for the ``alpha`` of the row after it."""
        if self._pending is None:
            return
        chunk, u, e, alpha = self._pending
        if alpha is None:
            alpha = np.full(u.shape, np.nan)
        elif self.order == "gauss-seidel":
            alpha = np.ascontiguousarray(np.append(alpha[1:], next_alpha))
        with np.errstate(over="ignore", invalid="ignore"):
            self.sums.add(u, e, alpha)
        self._pending = None
        self._through[chunk] = dataclasses.replace(self.sums)
        self._through.pop(chunk - 2 * TraceWriter.MAX_PENDING - 2, None)  # older than any write in flight

    def written_only(self, error: TraceError) -> None:
        """After writing the trace failed: the metrics' sums of the rows in the file only."""
        self.sums = self._through.get(error.written, MetricSums()) if error.written is not None else MetricSums()

    def close(self, final_bus: list[float] | None) -> None:
        """The last row (the bus at ``t_N``, when the run completed) and the trace file closed;
        raises :class:`~cosim.execution.recorder.TraceError` if writing it failed."""
        final = np.asarray(final_bus if final_bus is not None else [np.nan] * len(self.signals), dtype=float)
        if self.paper:
            self._fold_pending(final[self._alpha] if self._alpha is not None else np.nan)
        try:
            if final_bus is not None:
                self._append(final[None, :])
        finally:
            if self.writer is not None:
                writer, self.writer = self.writer, None
                writer.close()

    def metrics(self) -> dict[str, Any]:
        return self.sums.metrics(self.step) if self.paper else {}

    def trace(self) -> dict[str, np.ndarray]:
        table = np.concatenate(self._chunks) if self._chunks else np.zeros((0, len(self.signals)))
        return {"time": self._time(0, table.shape[0]), **{s: table[:, j] for j, s in enumerate(self.signals)}}


def run_ssp(path: str | Path, out_dir: str | Path | None = None, *, duration: float | None = None,
            step: float | None = None, order: str | None = None, timing: bool = False,
            exchange_in_initialization: bool = False, nanosecond_grid: bool = False,
            keep_trace: bool = True, isolate: bool = True) -> SSPResult:
    """Run the SSP archive (or the folder holding ``SystemStructure.ssd``) ``path``.

    ``duration``, ``step`` and ``order`` default to the file's default experiment and master
    annotation (step: required from one or the other). ``exchange_in_initialization``: set the
    connected inputs in initialisation mode too, as libcosim does (see
    :attr:`~cosim.execution.master.Master.exchange_in_initialization`); by default they are
    first set after ``fmi2ExitInitializationMode``, as in the native run. ``nanosecond_grid``:
    communication points and step sizes from whole nanoseconds, as libcosim computes them (see
    :attr:`~cosim.execution.master.Master.nanosecond_grid`).

    With ``out_dir``, the run's folder is a :class:`~cosim.execution.folder.RunFolder`, as a
    scenario run's: locked (another run into it: :class:`~cosim.execution.folder.OutputError`),
    ``trace.csv`` streamed to it as the run goes (``keep_trace=False``: not kept in memory as
    well) and ``metrics.json`` written however the run ends (a signal: ``interrupted``, with the
    steps done; a full disk: ``failed``). Raises :class:`SSPError` for a file it cannot run.

    ``isolate`` (the default): the FMUs run in a supervised child process
    (:mod:`cosim.execution.supervise`), so that one that crashes (a NULL pointer, an abort) or
    hangs ends the run with ``metrics.json`` saying which component, in which call, and the trace
    keeps its whole rows; ``isolate=False`` runs them in this process (for a debugger).
    """
    path = Path(path)
    if path.exists() and not path.is_file() and not path.is_dir():  # a device reads without end: zipfile
        raise SSPError(f"{path}: not an SSP archive: not a regular file")  # would read /dev/zero until killed
    with StopSignals() as stop, contextlib.ExitStack() as stack:
        work = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
        stack.callback(shutil.rmtree, work, ignore_errors=True)
        system = _read(path, work)
        check_bindings(system, path)
        master, n_steps = _system_master(system, path, duration, step, order, timing, exchange_in_initialization,
                                         nanosecond_grid)
        folder = stack.enter_context(RunFolder(out_dir)) if out_dir is not None else None
        return _run_system(system, master, n_steps, folder, stop, keep_trace, isolate, work)


def _read(path: Path, work: Path) -> System:
    """The system of the archive ``path``, unpacked into ``work`` (or of the folder ``path``)."""
    if path.is_dir():
        root = path
    else:
        try:
            with zipfile.ZipFile(path) as zf:
                unpacked = sum(info.file_size for info in zf.infolist())
                if unpacked > MAX_UNPACKED_BYTES:
                    raise SSPError(f"{path}: unpacks to {unpacked / 1e9:.3g} GB, more than the "
                                   f"{MAX_UNPACKED_BYTES / 1e9:.3g} GB an SSP archive may hold")
                zf.extractall(work)
        except (zipfile.BadZipFile, OSError) as exc:
            raise SSPError(f"{path}: not an SSP archive: {exc}") from None
        root = work
        # each FMU inside is unpacked again when it loads: its contents count against the same guard,
        # checked before any is unpacked (a small archive may hold an FMU of zeros that fills the disk)
        for inner in sorted(root.rglob("*.fmu")):
            try:
                size = unpacked_bytes(inner)
            except (zipfile.BadZipFile, OSError) as exc:
                raise SSPError(f"{path}: {inner.relative_to(root)}: not an FMU archive: {exc}") from None
            unpacked += size
            if unpacked > MAX_UNPACKED_BYTES:
                raise SSPError(f"{path}: with the FMUs inside it, unpacks to more than the "
                               f"{MAX_UNPACKED_BYTES / 1e9:.3g} GB an SSP archive may hold "
                               f"({inner.relative_to(root)} alone holds {size / 1e9:.3g} GB)")
    ssd = root / "SystemStructure.ssd"
    if not ssd.is_file():
        raise SSPError(f"{path}: no SystemStructure.ssd")
    try:
        return read_ssd(ssd, root)
    except SSPError as exc:  # read_ssd names the file inside; say which archive
        raise SSPError(f"{path}: {exc}") from None


#: The values an FMI 2.0 Integer (fmi2Integer, a C int) holds.
INT_RANGE = (-(2**31), 2**31 - 1)


def check_bindings(system: System, path: Path) -> None:
    """Each bound parameter against its FMU's model description, before anything runs: one the FMU
    does not have, a value that is not finite, or, for an Integer or Enumeration, not a whole number
    in fmi2Integer's range (it was cut to a C int silently) is :class:`SSPError` naming it. An FMU
    whose model description cannot be read is left to its loading, which says why."""
    for comp in system.components:
        if not comp.parameters:
            continue
        try:
            variables = _variables(comp.fmu)
        except Exception:  # any reader's error: the FMU's loading reports it in one line
            continue
        for key, value in comp.parameters.items():
            where = f"{path}: SystemStructure.ssd: component {comp.name!r}: parameter {key!r}"
            var = variables.get(key)
            if var is None or var.causality != "parameter":
                raise SSPError(f"{where}: {comp.fmu.name} has no such parameter")
            if not math.isfinite(value):
                raise SSPError(f"{where}: {value!r} is not a finite number")
            if var.type in ("Integer", "Enumeration") and (value != int(value) or
                                                           not INT_RANGE[0] <= value <= INT_RANGE[1]):
                raise SSPError(f"{where}: {value!r} is not an {var.type} (a whole number in "
                               f"{INT_RANGE[0]}..{INT_RANGE[1]})")


def unpacked_bytes(archive: Path) -> int:
    """The bytes the zip ``archive`` unpacks to, from its directory (nothing unpacked). An entry whose
    name leaves the archive's folder (absolute, or through ``..``) is refused as zipfile.BadZipFile:
    FMPy refuses one as it loads the FMU, a failed run instead of a refused input."""
    with zipfile.ZipFile(archive) as zf:
        for info in zf.infolist():
            name = info.filename.replace("\\", "/")
            if name.startswith("/") or re.match(r"^[A-Za-z]:", name) or ".." in name.split("/"):
                raise zipfile.BadZipFile(f"the entry {name!r} is outside the archive's folder")
        return sum(info.file_size for info in zf.infolist())


def _system_master(system: System, path: Path, duration, step, order, timing, exchange_in_initialization,
                   nanosecond_grid) -> tuple[Master, int]:
    """The system's components as slaves of the project's master, wired; and its steps."""
    duration = duration if duration is not None else system.duration
    step = step if step is not None else system.step
    order = order or system.order
    for name, value in (("step", step), ("duration", duration)):
        if value is not None and not math.isfinite(value):
            raise SSPError(f"{path}: the {name} must be finite (got {value})")
    if step is None or not step > 0:
        raise SSPError(f"{path}: no communication step: give --step (the file's master annotation has none)")
    if duration is None or not duration > 0:
        raise SSPError(f"{path}: no duration: give --duration (the file has no ssd:DefaultExperiment stopTime)")
    if order not in ORDERS:
        raise SSPError(f"{path}: the order must be one of {', '.join(ORDERS)} (got {order!r})")
    if not duration / step <= MAX_STEPS:
        raise SSPError(f"{path}: {duration!r} s in steps of {step!r} s is {duration / step:.3g} steps, more than "
                       f"the {MAX_STEPS:.0e} a run may have")
    n_steps = round(duration / step)
    if abs(n_steps * step - duration) > 1e-9 * duration:
        raise SSPError(f"{path}: the step {step!r} s does not divide the duration {duration!r} s")
    names = [c.name for c in system.components]
    for a, o, b, i in system.connections:
        for element in (a, b):
            if element not in names:
                raise SSPError(f"{path}: connection {a}.{o} -> {b}.{i}: no component {element!r}")
    sources = {}
    slaves = []
    for comp in system.components:
        variables = _variables(comp.fmu)
        connected = {o for a, o, _, _ in system.connections if a == comp.name}
        # every Real output is traced, the connected ones and the others (the controller's alpha)
        outs = tuple(v.name for v in variables.values() if v.causality == "output" and v.type == "Real")
        outs += tuple(sorted(connected - set(outs)))
        ins = tuple(i for _, _, b, i in system.connections if b == comp.name)
        for var_name, causality in [*((n, "output") for n in outs), *((n, "input") for n in ins)]:
            var = variables.get(var_name)
            if var is None or var.causality != causality or var.type != "Real":
                raise SSPError(f"{path}: component {comp.name!r}: {var_name!r} is not a Real {causality} "
                               f"of {comp.fmu.name}")
        for a, o, b, i in system.connections:
            if b == comp.name:
                if i in sources.get(comp.name, {}):
                    raise SSPError(f"{path}: input {comp.name}.{i} has two connections")
                sources.setdefault(comp.name, {})[i] = f"{a}.{o}"
        slaves.append(DirectFMUSlave(comp.fmu, comp.name, inputs=ins, outputs=outs))
    master = Master(step=step, order=order, start_time=system.start_time, settle=True, timing=timing,
                    exchange_in_initialization=exchange_in_initialization, nanosecond_grid=nanosecond_grid)
    for slave in slaves:
        master.add_slave(slave)
    for a, o, b, i in system.connections:
        master.connect(f"{a}.{o}", f"{b}.{i}")
    return master, n_steps


@dataclass
class _Stepped:
    """How the stepping ended, in this process or in the supervised child (pickled back)."""

    status: str
    error: str | None
    final_bus: list[float] | None
    timings: dict[str, float]
    stage: str = "stepping"


def _run_system(system: System, master: Master, n_steps: int, folder: RunFolder | None, stop: StopSignals,
                keep_trace: bool, isolate: bool, work: Path) -> SSPResult:
    """The run, its trace streamed and its metrics written, however it ends; with ``isolate``, the
    FMUs in a supervised child process (:mod:`cosim.execution.supervise`) and the recorder here."""
    names = [c.name for c in system.components]
    applied = [f"{s.name}.{i}" for s in master.slaves for i in s.inputs]
    n_bus = len(master.signals)
    running = {"status": "running", "system": system.name, "pid": os.getpid(), "steps_planned": n_steps}
    try:
        part = None
        if folder is not None:
            folder.start({}, running)
            part = folder.temporary("trace.csv")
        recorder = SSPRecorder(list(master.signals), applied, master.order, master.step, master.nanosecond_grid,
                               part, keep_trace, start_time=master.start_time)
    except OSError as exc:
        raise folder.error(exc) from None
    hold_for_test("setup", stop)
    warnings: list[str] = []
    try:
        if isolate:
            child_tmp = work / "fmus"
            child_tmp.mkdir()
            stepped, death = run_supervised(functools.partial(_step, system, master, n_steps, stop),
                                            master.terminate, stop, child_tmp,
                                            on_rows=lambda rows: recorder.observe_rows(rows, n_bus),
                                            row_len=n_bus + len(applied))
            if stepped is None:
                stepped = _after_death(death, master, names, recorder.rows, stop)
            elif death is not None:  # the results were all sent: only the ending failed
                warnings.append(f"after the run, {death.describe(names, _time_of(master))}")
        else:
            try:
                stepped = _step(system, master, n_steps, stop, recorder)
            finally:
                master.terminate()
    except TraceError:  # writing the trace failed (said below, when the recorder closes)
        stepped = _Stepped("ok", None, None, {})
    status, error, stage = stepped.status, stepped.error, stepped.stage
    hold_for_test("trace", stop)
    steps = recorder.rows
    try:
        recorder.close(stepped.final_bus if status == "ok" else None)
    except TraceError as exc:  # a full disk: the file keeps its whole rows, the metrics are theirs
        status, stage = "failed", "writing the trace"
        error = f"{error}; {exc}" if error else str(exc)
        recorder.written_only(exc)
        steps = min(steps, exc.rows)  # the rows in the file
    if stop.signal is not None and status == "ok":  # it came after the last step
        status, stage = "interrupted", "writing the trace"
        error = (f"interrupted by {stop.name} after the last step, while the trace was written; "
                 f"all {steps} steps are in it")
    metrics: dict[str, Any] = {
        **recorder.metrics(),
        "status": status, "error": error, "steps": steps, "steps_planned": n_steps, "order": master.order,
        "step": master.step, "system": system.name, "components": names,
        "exchange_in_initialization": master.exchange_in_initialization, "nanosecond_grid": master.nanosecond_grid,
        "isolated": isolate,
    }
    if warnings:
        metrics["warnings"] = warnings
    if status != "ok":
        metrics["stopped_while"] = stage
    if master.timing:
        metrics["timings_s"] = dict(stepped.timings)
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    trace = recorder.trace()
    if folder is not None:
        if part is not None:
            folder.keep(part, "trace.csv")
        reason = folder.finish(metrics)
        if reason is not None:
            if status == "ok":
                status = metrics["status"] = "failed"
            error = metrics["error"] = f"{error}; {reason}" if error else reason
    return SSPResult(trace, metrics, status, error, signal=stop.signal)


def _step(system: System, master: Master, n_steps: int, stop: StopSignals, observer) -> _Stepped:
    """The steps, each chunk's rows to ``observer``; the slaves are left for ``master.terminate()``."""
    status, error = "ok", None
    try:
        master.run(n_steps, {c.name: c.parameters for c in system.components}, observers=[observer], stop=stop,
                   terminate=False)
    except Interrupted as exc:
        status, error = "interrupted", str(exc)
    except TraceError:
        pass  # said when the recorder closes
    except SlaveError as exc:
        status, error = "failed", str(exc)
    except Exception as exc:  # a bug: keep what was computed, say why
        status, error = "failed", f"{type(exc).__name__}: {exc}"
    return _Stepped(status, error, getattr(master, "final_bus", None), dict(master.timings))


def _time_of(master: Master) -> Callable[[int], float]:
    times = step_times(master.start_time, master.step, master.nanosecond_grid)
    return lambda k: times(k)[0]


def _after_death(death: Death, master: Master, names: list[str], steps: int, stop: StopSignals) -> _Stepped:
    """How a run whose child process died ended: why, and where."""
    error = death.describe(names, _time_of(master))
    status = "failed"
    if death.killed and stop.signal is not None:
        status, error = "interrupted", f"interrupted by {stop.name}: {error}"
    stage = "stepping" if death.call in (SET_REAL, DO_STEP, GET_REAL, CONTROLLER) or death.step >= 0 else "setting up"
    return _Stepped(status, f"{error}; the trace keeps the {steps} steps before", None, {}, stage)


__all__ = ["SSPError", "enumerations_as_integers", "export_ssp", "read_ssd", "run_ssp"]
