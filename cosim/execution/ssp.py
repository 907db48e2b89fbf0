"""SSP 1.0 systems: the paper experiment exported as one, and SSPs of FMI 2.0 and 3.0 CS FMUs run.

:func:`export_ssp` writes a scenario as an SSP 1.0 archive: ``SystemStructure.ssd`` with four
components (the controller, the load PID, the bench and the references, in that order), their
connections (docs/model.md §5) and the scenario's parameter values bound inline, and the four FMUs
under ``resources/``. The master's settings (step, order) go into an annotation of the default
experiment (``org.pneumatic-cosim.master``); other tools ignore it.

:func:`run_ssp` runs an SSP of FMI 2.0 Co-Simulation FMUs, and of FMI 3.0 ones whose connected and
traced variables are Float64 (:mod:`cosim.execution.fmi3`; the two mixed in one system), given as an
archive, its unpacked folder or a bare ``.ssd``, with the project's master
(:mod:`cosim.execution.master`), as docs/model.md §5 ("Another tool's SSP") states: each FMU
checked first (:func:`_fmu_info`: FMI 2.0 or 3.0, Co-Simulation,
a binary for this platform, no entry outside it); connections of any FMI 2.0 type, one type at both
ends; the components stepped in the sequence of the connections and the FMUs' direct dependencies
(``graph``; this project's export keeps its file order, ``file``), Gauss-Seidel or Jacobi;
algebraic loops refused (:func:`_loop`); the bound parameters and input start values set before
initialisation; the step from the FMUs' default experiments when the file gives none. Into its
output folder, a :class:`~cosim.execution.folder.RunFolder` as a scenario run's (locked,
``metrics.json`` on every ending), it streams the trace (:class:`SSPRecorder`), one row per
communication point ``t_0 .. t_N`` of every output as it is on the bus at that time: ``trace.csv``
when every signal is Real (the C kernel steps such a system), ``trace.parquet`` of typed columns
otherwise (the reference loop steps it); and writes ``metrics.json`` (docs/model.md §5's metrics
when the system has a ``controller.u`` wired into a bench ``u``, a ``y`` and a ``y_ref``; the step
and the sequence taken; an FMU's end of the simulation, ``terminated``).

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
from fmpy import platform as fmpy_platform
from fmpy import platform_tuple, read_model_description, sharedLibraryExtension

from controller.compiled import MODE_CODES, POLICY_CODES, supports
from controller.fmus import MEASURED, NOMINAL_KEYS, REFERENCE
from controller.laws import Continuous

from ..fmus import build_all
from ..scenario import MAX_STEPS, Scenario, bench_parameters
from .algorithm import sequence as sequence_of
from .algorithm import step_times
from .calls import CONTROLLER, DO_STEP, GET_REAL, SET_REAL
from .fmi3 import FMI3Slave, is_fmi3
from .folder import RunFolder
from .master import Interrupted, Master
from .recorder import MetricSums, TraceError, TraceWriter
from .run import make_controller
from .signals import StopSignals, hold_for_test
from .slaves import DirectFMUSlave, SlaveError, SlaveTerminated, TypedFMUSlave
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
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)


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
    bench = {k: (int(v) if k == "flow_model" else v) for k, v in bench_parameters(scenario.bench).items()}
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


#: FMPy's type names of a variable the SSP binds as an ``ssv:Integer`` (FMI 2.0's, FMI 3.0's) and
#: of one it connects as a Real
INTEGER_TYPES = ("Integer", "Enumeration", "Int32")
REAL_TYPES = ("Real", "Float64")


def _value(var: Any, value: float | int) -> str:
    if var.type in INTEGER_TYPES:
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
            tag = "Integer" if variables[key].type in INTEGER_TYPES else "Real"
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
        f'        <master xmlns="{MASTER_NS}" step="{step!r}" order="{order}" sequence="file"/>',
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
    if integer_enumerations and any(is_fmi3(read_model_description(str(c.fmu))) for c in components):
        raise SSPError("--integer-enumerations rewrites FMI 2.0 archives (for libcosim); these are FMI 3.0")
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
    #: ``file``: the components step in the file's order (this project's export: its controller
    #: samples and holds its command, which no ModelStructure says); ``graph``: in the order the
    #: connections and the FMUs' direct dependencies give (:func:`~cosim.execution.algorithm.sequence`)
    sequence: str = "graph"
    #: where the step came from, when the file gave one
    step_from: str | None = None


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
                if kind not in BINDING_KINDS:
                    raise SSPError(f"{where}: component {name!r}: parameter {par.get('name')!r}: {kind} values "
                                   "are not supported")
                try:
                    params[par.get("name", "")] = _binding_value(kind, value.get("value"))
                except ValueError:
                    raise SSPError(f"{where}: component {name!r}: parameter {par.get('name')!r}: "
                                   f"{value.get('value')!r} is not a {kind} value") from None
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
    sequence = "graph"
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
            # an annotation without one is this project's export from before it was written: file order
            sequence = master.get("sequence", "file")
            if sequence not in SEQUENCES:
                raise SSPError(f"{where}: the master annotation's sequence must be one of {', '.join(SEQUENCES)} "
                               f"(got {sequence!r})")
    return System(doc.get("name", ssd.parent.name), components, connections, duration, step, order, start,
                  sequence, "the master annotation" if step is not None else None)


def _binding_value(kind: str, text: str | None) -> float | int | bool | str:
    """The value of an ``ssv:<kind> value="text"`` binding; ``ValueError`` if it is not one."""
    if text is None:
        raise ValueError(kind)
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise ValueError(text)
        return text in ("true", "1")
    return text


#: The stepping orders of docs/model.md §5.
ORDERS = ("gauss-seidel", "jacobi")
#: Where the components' stepping sequence comes from (:attr:`System.sequence`).
SEQUENCES = ("graph", "file")
#: The kinds of value an ``ssv:Parameter`` may hold here (SSP 1.0's, but the ``Binary`` and unit-only ones).
BINDING_KINDS = ("Real", "Integer", "Enumeration", "Boolean", "String")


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
    """What :func:`run_ssp` produced; ``status`` is ``ok``, ``terminated`` (an FMU ended the
    simulation, metrics' ``terminated`` says which and when), ``failed`` or ``interrupted``."""

    trace: dict[str, np.ndarray]
    metrics: dict[str, Any]
    status: str
    error: str | None = None
    signal: int | None = None  #: the signal that interrupted the run, if one did

    @property
    def ok(self) -> bool:
        """The run went to its end: the stop time, or the time an FMU ended the simulation."""
        return self.status in ("ok", "terminated")


#: The trace's column type of each FMI type (a String column: Python ``str``, Parquet's string).
COLUMN_TYPES: dict[str, Any] = {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32,
                                "Boolean": np.bool_, "String": object}


class SSPRecorder:
    """Observer of an SSP run: its trace streamed to a file (and kept in memory if asked), one row
    per communication point ``t_0 .. t_N`` of every signal as it is on the bus at that time, and
    docs/model.md §5's metrics folded chunk by chunk, when the system has the signals: the command
    as the bench applied it (``bench.u``), ``e = bench.y - reference.y_ref`` at ``t_k``, the
    controller's ``alpha`` of step k (under Gauss-Seidel the bus at ``t_k`` holds the previous
    step's outputs, so step k's ``alpha`` is the next row's: each chunk waits for the next one's
    first row). Memory is flat in the run length unless the trace is kept."""

    def __init__(self, signals: list[str], applied: list[str], order: str, step: float, nanosecond_grid: bool,
                 path: Path | None = None, keep: bool = True, start_time: float = 0.0,
                 types: list[str] | None = None) -> None:
        self.signals, self.order, self.step, self.start_time = signals, order, step, start_time
        #: each signal's FMI type; all Real: ``trace.csv`` of doubles, else ``trace.parquet`` of
        #: typed columns (:data:`COLUMN_TYPES`: CSV keeps no types and no String as it was)
        self.types = list(types) if types is not None else ["Real"] * len(signals)
        self.typed = any(t != "Real" for t in self.types)
        #: each Real signal that was not a finite number at some point: (its first such time, the value)
        self.non_finite: dict[str, tuple[float, float]] = {}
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
        fmt, name = ("parquet", "trace.parquet") if self.typed else ("csv", "trace.csv")
        self.writer = TraceWriter(path, ("time", *signals), fmt=fmt, name=name) if path is not None else None

    def _time(self, k0: int, n: int) -> np.ndarray:
        k = np.arange(k0, k0 + n)  # t_k = t_0 + k h, the master's time (the default experiment's startTime)
        return self.start_time + (k * self.h_ns / 1e9 if self.h_ns is not None else k * self.step)

    def _append(self, bus: np.ndarray) -> None:
        """Rows of the trace: the bus at each point, its time first (tagged with their chunk)."""
        n = bus.shape[0]
        if self.keep:
            self._chunks.append(bus.copy())
        if self.writer is not None and n:
            self.writer.append([self._time(self.rows, n), *(self._column(bus[:, j], j) for j in range(bus.shape[1]))],
                               tag=self._chunk)

    def _column(self, values: np.ndarray, j: int) -> np.ndarray:
        """Signal ``j``'s values as the array of its type (the rows of a typed run are objects)."""
        if not self.typed:
            return np.ascontiguousarray(values)
        kind = COLUMN_TYPES[self.types[j]]
        return np.array(values.tolist(), dtype=kind) if kind is not object else np.array(
            [str(v) for v in values], dtype=object)

    def observe_rows(self, rows: np.ndarray, n_bus: int) -> None:
        bus, inputs = rows[:, :n_bus], rows[:, n_bus:]
        if not rows.shape[0]:
            return
        self._chunk += 1
        self._append(bus)
        self._look_for_non_finite(bus)
        self.rows += rows.shape[0]
        if not self.paper:
            return
        # (dtype=float: a typed system's rows are objects; a run of doubles keeps its bits)
        alpha = None if self._alpha is None else np.ascontiguousarray(bus[:, self._alpha], dtype=float)
        self._fold_pending(alpha[0] if alpha is not None else np.nan)
        u = np.ascontiguousarray(inputs[:, self._u], dtype=float)
        e = np.ascontiguousarray(bus[:, self._y] - bus[:, self._y_ref], dtype=float)
        self._pending = (self._chunk, u, e, alpha)

    def _look_for_non_finite(self, bus: np.ndarray) -> None:
        """Note each Real signal's first value that is not a finite number, and when (an FMU that
        answers NaN or infinity at fmi2OK: a run outside any model's validity is not reported as fine)."""
        for j, signal in enumerate(self.signals):
            if self.types[j] != "Real" or signal in self.non_finite:
                continue
            column = np.asarray(bus[:, j], dtype=float)
            bad = np.flatnonzero(~np.isfinite(column))
            if bad.size:
                self.non_finite[signal] = (float(self._time(self.rows + int(bad[0]), 1)[0]), float(column[bad[0]]))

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
        final = np.asarray(final_bus if final_bus is not None else [np.nan] * len(self.signals),
                           dtype=object if self.typed else float)
        if self.paper:
            self._fold_pending(final[self._alpha] if self._alpha is not None else np.nan)
        try:
            if final_bus is not None:
                self._look_for_non_finite(final[None, :])
                self._append(final[None, :])
        finally:
            if self.writer is not None:
                writer, self.writer = self.writer, None
                writer.close()

    def metrics(self) -> dict[str, Any]:
        return self.sums.metrics(self.step) if self.paper else {}

    def trace(self) -> dict[str, np.ndarray]:
        table = np.concatenate(self._chunks) if self._chunks else np.zeros((0, len(self.signals)))
        return {"time": self._time(0, table.shape[0]),
                **{s: self._column(table[:, j], j) for j, s in enumerate(self.signals)}}


def run_ssp(path: str | Path, out_dir: str | Path | None = None, *, duration: float | None = None,
            step: float | None = None, order: str | None = None, timing: bool = False,
            exchange_in_initialization: bool = False, nanosecond_grid: bool = False,
            keep_trace: bool = True, sequence: str | None = None, isolate: bool = True) -> SSPResult:
    """Run the SSP archive (or the folder holding ``SystemStructure.ssd``) ``path``.

    ``duration``, ``step`` and ``order`` default to the file's default experiment and master
    annotation; without a step there, the step every FMU's DefaultExperiment gives, if they agree.
    ``sequence``: ``graph`` or ``file``, the order the components step in (default: the file's
    annotation, ``graph`` without one; see :class:`System`). A bare ``.ssd`` (its FMUs beside
    it) and a folder holding ``SystemStructure.ssd`` run too. ``exchange_in_initialization``: set the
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
        master, n_steps, details = _system_master(system, path, duration, step, order, timing,
                                                  exchange_in_initialization, nanosecond_grid, sequence)
        folder = stack.enter_context(RunFolder(out_dir)) if out_dir is not None else None
        return _run_system(system, master, n_steps, folder, stop, keep_trace, details, isolate, work)


def _read(path: Path, work: Path) -> System:
    """The system of the archive ``path``, unpacked into ``work`` (or of the folder ``path``
    holding ``SystemStructure.ssd``, or of the bare ``.ssd`` file ``path``, its FMUs beside it)."""
    ssd_name = "SystemStructure.ssd"
    if path.is_dir():
        root = path
    elif path.suffix.lower() == ".ssd" and path.is_file():
        root, ssd_name = path.parent, path.name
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
    ssd = root / ssd_name
    if not ssd.is_file():
        raise SSPError(f"{path}: no SystemStructure.ssd")
    try:
        return read_ssd(ssd, root)
    except SSPError as exc:  # read_ssd names the file inside; say which archive
        raise SSPError(f"{path}: {exc}") from None


#: The values an FMI 2.0 Integer (fmi2Integer, a C int) holds.
INT_RANGE = (-(2**31), 2**31 - 1)


def unpacked_bytes(archive: Path) -> int:
    """The bytes the zip ``archive`` unpacks to, from its directory (nothing unpacked); an inner
    FMU's entries outside its folder are refused by :func:`_fmu_info`, naming the component."""
    with zipfile.ZipFile(archive) as zf:
        return sum(info.file_size for info in zf.infolist())


#: The FMI 2.0 types; a connection joins two variables of one type.
FMI_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


@dataclass
class FMUInfo:
    """What the master needs of one component's FMU, read from its ``modelDescription.xml``."""

    variables: dict[str, Any]  #: name -> FMPy's ScalarVariable
    #: output name -> the inputs it depends on directly (ModelStructure/Outputs; an output whose
    #: ``dependencies`` attribute is absent depends on every input, FMI 2.0 §2.2.8)
    depends: dict[str, set[str]]
    step_size: float | None  #: its DefaultExperiment stepSize, if it gives one
    fmi3: bool = False  #: an FMI 3.0 FMU (its Float64 variables are the Reals of the others)


def _fmu_info(path: Path, comp: Component) -> FMUInfo:
    """Check that ``comp``'s FMU is one this master can run (an FMI 2.0 Co-Simulation FMU with a
    binary for this platform, no entry outside its folder) and read it; :class:`SSPError` in one
    line naming the archive, the component and what is wrong otherwise."""
    where = f"{path}: component {comp.name!r} ({comp.fmu.name})"
    try:
        with zipfile.ZipFile(comp.fmu) as zf:
            names = zf.namelist()
            text = zf.read("modelDescription.xml") if "modelDescription.xml" in names else None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SSPError(f"{where}: not an FMU archive: {exc}") from None
    for entry in names:
        if entry.startswith(("/", "\\")) or ".." in Path(entry).parts or (len(entry) > 1 and entry[1] == ":"):
            raise SSPError(f"{where}: the entry {entry!r} is outside the FMU's folder (an absolute path or '..')")
    if text is None:
        raise SSPError(f"{where}: no modelDescription.xml")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise SSPError(f"{where}: modelDescription.xml is not XML: {exc}") from None
    version = root.get("fmiVersion", "")
    if root.tag == "fmiModelDescription" and version.startswith("1."):
        raise SSPError(f"{where}: an FMI {version} FMU; this master runs FMI 2.0 and 3.0 Co-Simulation FMUs")
    if root.tag != "fmiModelDescription" or version not in ("2.0", "3.0"):
        raise SSPError(f"{where}: modelDescription.xml is not an FMI 2.0 or 3.0 model description "
                       f"(root {root.tag!r}, fmiVersion {version!r})")
    if root.find("CoSimulation") is None:
        kind = ("Model Exchange only" if root.find("ModelExchange") is not None
                else "neither Co-Simulation nor Model Exchange")
        raise SSPError(f"{where}: the FMU is {kind}; this master runs FMI 2.0 and 3.0 Co-Simulation FMUs")
    try:
        md = read_model_description(str(comp.fmu))
    except Exception as exc:  # FMPy's checks of the description: one line of them
        first = " ".join(str(exc).split())
        raise SSPError(f"{where}: invalid modelDescription.xml: {first[:300]}") from None
    fmi3 = version == "3.0"
    platform = platform_tuple if fmi3 else fmpy_platform  # FMI 3.0 names its folders x86_64-linux, ...
    binary = f"binaries/{platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if binary not in names:
        present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                          and n.split("/")[1]})
        has = f"it has binaries for {', '.join(present)} only" if present else "it has no binaries"
        raise SSPError(f"{where}: no {binary} for this platform ({platform}); {has}")
    variables = {v.name: v for v in md.modelVariables}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    depends = {v.name: set(inputs) for v in md.modelVariables if v.causality == "output"}
    for unknown in md.outputs:
        if unknown.dependencies is not None:
            depends[unknown.variable.name] = {d.name for d in unknown.dependencies if d.name in inputs}
    experiment = md.defaultExperiment
    step_size = float(experiment.stepSize) if experiment is not None and experiment.stepSize else None
    return FMUInfo(variables, depends, step_size, fmi3)


def _kind(fmi_type: str) -> str:
    """The FMI 2.0 name of a variable's type: an FMI 3.0 Float64 is a Real (:data:`REAL_TYPES`), an
    Int32 an Integer; FMI 2.0's names stay."""
    return "Real" if fmi_type in REAL_TYPES else "Integer" if fmi_type == "Int32" else fmi_type


def _fits(kind: str, value: object) -> bool:
    """Whether a binding's ``value`` (:func:`_binding_value`'s) can set a variable of FMI type
    ``kind``: a number a Real, an integer an Integer or Enumeration (an integral Real too), a
    Boolean a Boolean, a String a String."""
    if kind == "Real":
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind in ("Integer", "Enumeration"):
        return (isinstance(value, int) and not isinstance(value, bool)) or (
            isinstance(value, float) and value.is_integer())
    return isinstance(value, bool) if kind == "Boolean" else isinstance(value, str)


def _default_step(path: Path, infos: dict[str, FMUInfo]) -> float:
    """The step every FMU's DefaultExperiment gives, when they agree; :class:`SSPError` otherwise."""
    given = {name: info.step_size for name, info in infos.items()}
    if any(v is None for v in given.values()):
        missing = ", ".join(n for n, v in given.items() if v is None)
        raise SSPError(f"{path}: no communication step: give --step (the file has no master annotation of this "
                       f"project and no DefaultExperiment stepSize in {missing})")
    if len(set(given.values())) > 1:
        listed = ", ".join(f"{n} {v!r} s" for n, v in given.items())
        raise SSPError(f"{path}: no communication step: give --step (the FMUs' DefaultExperiment stepSize "
                       f"differ: {listed})")
    return next(iter(given.values()))


def _loop(components: list[str], connections, infos: dict[str, FMUInfo]) -> list[str] | None:
    """An algebraic loop of the system, as the variables around it (``comp.var``, the first again
    at the end), or ``None``: a cycle of connections and direct dependencies (output <- input)."""
    edges: dict[str, list[str]] = {}
    for a, o, b, i in connections:
        edges.setdefault(f"{a}.{o}", []).append(f"{b}.{i}")
    for name in components:
        for out, inputs in infos[name].depends.items():
            for inp in sorted(inputs):
                edges.setdefault(f"{name}.{inp}", []).append(f"{name}.{out}")
    done: set[str] = set()
    for root in list(edges):
        if root in done:
            continue
        path, on_path, todo = [root], {root}, [iter(edges.get(root, ()))]  # depth first, without recursion
        while todo:
            nxt = next(todo[-1], None)
            if nxt is None:  # every edge from the last node followed: no loop through it
                node = path.pop()
                done.add(node)
                on_path.discard(node)
                todo.pop()
            elif nxt in on_path:
                return [*path[path.index(nxt):], nxt]
            elif nxt not in done:
                path.append(nxt)
                on_path.add(nxt)
                todo.append(iter(edges.get(nxt, ())))
    return None


def _system_master(system: System, path: Path, duration, step, order, timing, exchange_in_initialization,
                   nanosecond_grid, sequence=None) -> tuple[Master, int, dict[str, Any]]:
    """The system's components as slaves of the project's master, wired; its steps; and what the
    run's metrics say of them: where the step came from, the sequence and the outputs' types."""
    names = [c.name for c in system.components]
    for a, o, b, i in system.connections:
        for element in (a, b):
            if element not in names:
                raise SSPError(f"{path}: connection {a}.{o} -> {b}.{i}: no component {element!r}")
    infos = {c.name: _fmu_info(path, c) for c in system.components}
    step_from = "--step" if step is not None else system.step_from
    duration = duration if duration is not None else system.duration
    step = step if step is not None else system.step
    order = order or system.order
    for name, value in (("step", step), ("duration", duration)):
        if value is not None and not math.isfinite(value):
            raise SSPError(f"{path}: the {name} must be finite (got {value})")
    if step is None:
        step, step_from = _default_step(path, infos), "the FMUs' DefaultExperiment stepSize"
    if not step > 0:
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
    rule = sequence or system.sequence
    if rule not in SEQUENCES:
        raise SSPError(f"{path}: the sequence must be one of {', '.join(SEQUENCES)} (got {rule!r})")
    sources: dict[str, dict[str, str]] = {}
    for a, o, b, i in system.connections:
        start, end = infos[a].variables.get(o), infos[b].variables.get(i)
        for comp, var_name, var, causality in ((a, o, start, "output"), (b, i, end, "input")):
            if var is None or var.causality != causality:
                raise SSPError(f"{path}: connection {a}.{o} -> {b}.{i}: {var_name!r} is not an {causality} of "
                               f"{comp}'s FMU")
        if _kind(start.type) != _kind(end.type):
            raise SSPError(f"{path}: connection {a}.{o} -> {b}.{i}: {a}.{o} is {start.type}, {b}.{i} is {end.type}")
        if i in sources.get(b, {}):
            raise SSPError(f"{path}: input {b}.{i} has two connections")
        sources.setdefault(b, {})[i] = f"{a}.{o}"
    for comp in system.components:  # each binding against its FMU: the run sets none it cannot
        for key, value in comp.parameters.items():
            where = f"{path}: component {comp.name!r}: the binding {key!r}"
            var = infos[comp.name].variables.get(key)
            if var is None or var.causality not in ("parameter", "input"):
                raise SSPError(f"{where} is not a parameter or an input of {comp.fmu.name}")
            kind = _kind(var.type)
            if isinstance(value, float) and not math.isfinite(value):
                raise SSPError(f"{where}: {value!r} is not a finite number")
            if kind in ("Integer", "Enumeration") and isinstance(value, int | float) and not isinstance(value, bool) \
                    and (value != int(value) or not INT_RANGE[0] <= value <= INT_RANGE[1]):
                # a whole number a C int holds (1e30 was cut to one silently)
                raise SSPError(f"{where}: {value!r} is not an {var.type} (a whole number in "
                               f"{INT_RANGE[0]}..{INT_RANGE[1]})")
            if not _fits(kind, value):
                raise SSPError(f"{where}: {value!r} is not a {var.type} value, as {comp.fmu.name} declares it")
    loop = _loop(names, system.connections, infos)
    if loop is not None:
        raise SSPError(f"{path}: an algebraic loop (each output depends directly on the input before it): "
                       f"{' -> '.join(loop)}; this master does not iterate on loops (docs/model.md §5)")
    slaves = []
    for comp in system.components:
        variables = infos[comp.name].variables
        connected = {o for a, o, _, _ in system.connections if a == comp.name}
        # every output is traced, the connected ones and the others (the controller's alpha)
        outs = tuple(v.name for v in variables.values() if v.causality == "output")
        outs += tuple(sorted(connected - set(outs)))
        ins = tuple(i for _, _, b, i in system.connections if b == comp.name)
        if infos[comp.name].fmi3:  # under the kernel through the FMI 3.0 shim: its Float64 variables
            other = [n for n in (*ins, *sorted(connected)) if variables[n].type not in REAL_TYPES]
            outs = tuple(n for n in outs if variables[n].type in REAL_TYPES)  # its other outputs untraced
            if other:
                kind = variables[other[0]].type
                raise SSPError(f"{path}: component {comp.name!r}: {other[0]!r} is an FMI 3.0 {kind}; this master "
                               "connects the Float64 variables of FMI 3.0 FMUs only")
            slaves.append(FMI3Slave(comp.fmu, comp.name, inputs=ins, outputs=outs))
            continue
        typed = any(variables[n].type != "Real" for n in (*outs, *ins))
        kind = TypedFMUSlave if typed else DirectFMUSlave
        slaves.append(kind(comp.fmu, comp.name, inputs=ins, outputs=outs))
    needs: dict[str, set[str]] = {}
    prefers: dict[str, set[str]] = {}
    for a, _, b, i in system.connections:
        if a == b:
            continue
        direct = any(i in inputs for inputs in infos[b].depends.values())
        (needs if direct else prefers).setdefault(b, set()).add(a)
    steps_in = names if rule == "file" else sequence_of(names, needs, prefers)
    # Jacobi: a slave set before a source resolved an output of direct feedthrough is set again;
    # not in the file's order, which steps as written (libcosim's one step of delay, docs/model.md §5)
    position = {n: k for k, n in enumerate(steps_in)}
    again = () if rule == "file" else tuple(n for n in steps_in if any(
        position[a] > position[n] and infos[a].depends.get(o) for a, o, b, _ in system.connections if b == n))
    master = Master(step=step, order=order, start_time=system.start_time, settle=True, timing=timing,
                    exchange_in_initialization=exchange_in_initialization, nanosecond_grid=nanosecond_grid,
                    sequence=list(steps_in), again=again)
    for slave in slaves:
        master.add_slave(slave)
    for a, o, b, i in system.connections:
        master.connect(f"{a}.{o}", f"{b}.{i}")
    details = {"step_from": step_from, "sequence": list(steps_in), "sequence_from": rule,
               "types": {f"{s.name}.{o}": _kind(infos[s.name].variables[o].type) for s in slaves
                         for o in s.outputs}}
    return master, n_steps, details


@dataclass
class _Stepped:
    """How the stepping ended, in this process or in the supervised child (pickled back)."""

    status: str
    error: str | None
    final_bus: list[float] | None
    timings: dict[str, float]
    stage: str = "stepping"
    ended: dict[str, Any] | None = None  #: the component that ended the simulation itself, and when


def _run_system(system: System, master: Master, n_steps: int, folder: RunFolder | None, stop: StopSignals,
                keep_trace: bool, details: dict[str, Any], isolate: bool, work: Path) -> SSPResult:
    """The run, its trace streamed and its metrics written, however it ends; with ``isolate``, the
    FMUs in a supervised child process (:mod:`cosim.execution.supervise`) and the recorder here."""
    names = [c.name for c in system.components]
    applied = [f"{s.name}.{i}" for s in master.slaves for i in s.inputs]
    n_bus = len(master.signals)
    running = {"status": "running", "system": system.name, "pid": os.getpid(), "steps_planned": n_steps}
    types = [details["types"].get(n, "Real") for n in master.signals]
    trace_name = "trace.csv" if all(t == "Real" for t in types) else "trace.parquet"
    try:
        part = None
        if folder is not None:
            folder.start({}, running)
            part = folder.temporary(trace_name)
        recorder = SSPRecorder(list(master.signals), applied, master.order, master.step, master.nanosecond_grid,
                               part, keep_trace, start_time=master.start_time, types=types)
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
        recorder.close(stepped.final_bus if status in ("ok", "terminated") else None)
    except TraceError as exc:  # a full disk: the file keeps its whole rows, the metrics are theirs
        status, stage = "failed", "writing the trace"
        error = f"{error}; {exc}" if error else str(exc)
        recorder.written_only(exc)
        steps = min(steps, exc.rows)  # the rows in the file
    if stop.signal is not None and status in ("ok", "terminated"):  # it came after the last step
        status, stage = "interrupted", "writing the trace"
        error = (f"interrupted by {stop.name} after the last step, while the trace was written; "
                 f"all {steps} steps are in it")
    metrics: dict[str, Any] = {
        **recorder.metrics(),
        "status": status, "error": error, "steps": steps, "steps_planned": n_steps, "order": master.order,
        "step": master.step, "step_from": details["step_from"], "system": system.name, "components": names,
        "sequence": details["sequence"], "sequence_from": details["sequence_from"],
        "exchange_in_initialization": master.exchange_in_initialization, "nanosecond_grid": master.nanosecond_grid,
        "trace": trace_name, "isolated": isolate,
    }
    if trace_name != "trace.csv":
        metrics["types"] = {n: t for n, t in zip(master.signals, types) if t != "Real"}
    if stepped.ended is not None:
        metrics["terminated"] = stepped.ended
    warnings += [f"{signal} is not a finite number from t = {t:.9g} s ({value}); the FMU said fmi2OK"
                 for signal, (t, value) in recorder.non_finite.items()]
    if warnings:
        metrics["warnings"] = warnings
    if status not in ("ok", "terminated"):
        metrics["stopped_while"] = stage
    if master.timing:
        metrics["timings_s"] = dict(stepped.timings)
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    trace = recorder.trace()
    if folder is not None:
        if part is not None:
            folder.keep(part, trace_name)
        reason = folder.finish(metrics)
        if reason is not None:
            if status in ("ok", "terminated"):
                status = metrics["status"] = "failed"
            error = metrics["error"] = f"{error}; {reason}" if error else reason
    return SSPResult(trace, metrics, status, error, signal=stop.signal)


def _step(system: System, master: Master, n_steps: int, stop: StopSignals, observer) -> _Stepped:
    """The steps, each chunk's rows to ``observer``; the slaves are left for ``master.terminate()``."""
    status, error, ended = "ok", None, None
    final_bus: list | None = None
    try:
        master.run(n_steps, {c.name: c.parameters for c in system.components}, observers=[observer], stop=stop,
                   terminate=False)
        final_bus = master.final_bus
    except SlaveTerminated as exc:  # the FMU ended the simulation: a clean end, at that time
        status, final_bus = "terminated", exc.final_bus
        ended = {"component": exc.slave, "time": exc.time}
    except Interrupted as exc:
        status, error = "interrupted", str(exc)
    except TraceError:
        pass  # said when the recorder closes
    except SlaveError as exc:
        status, error = "failed", str(exc)
    except Exception as exc:  # a bug: keep what was computed, say why
        status, error = "failed", f"{type(exc).__name__}: {exc}"
    return _Stepped(status, error, final_bus, dict(master.timings), ended=ended)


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
