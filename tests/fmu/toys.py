"""Small FMI 2.0 Co-Simulation FMUs built by the tests, and SSP archives of them (issue 26).

Each toy is ``tests/fmu/c/toy_fmu.c`` (the FMI functions, variables in four arrays by type) with a
model of a few lines of C, compiled with the machine's C compiler when a test asks for it: CI
fetches nothing. :func:`build` writes the FMU (its ``modelDescription.xml`` from the variable list,
the ``ModelStructure`` from the declared direct dependencies); :func:`ssp` writes an SSP 1.0
archive of components, connections and bindings, with no master annotation of this project (as
another tool would write it) unless asked.
"""

from __future__ import annotations

import subprocess
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmu_plant.build import FMI_HEADER_DIR, find_compiler

C_DIR = Path(__file__).parent / "c"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


@dataclass(frozen=True)
class Var:
    """One variable: ``type`` one of :data:`TYPES`; ``depends``: the inputs an output depends on
    directly (``None``: the attribute left out, which FMI 2.0 reads as every input)."""

    name: str
    type: str
    causality: str
    start: object = None
    depends: tuple[str, ...] | None = ()


@dataclass(frozen=True)
class Toy:
    """A toy FMU: its variables, the body of ``calc(m)`` and of ``step(m, t, h)`` (C; variables as
    ``R(name)``, ``I(name)``, ``B(name)``, ``S(name)``), its default experiment's step."""

    name: str
    variables: tuple[Var, ...]
    calc: str = ""
    step: str = ""
    step_size: float | None = 0.1

    def refs(self) -> dict[str, int]:
        """The value reference of each variable: its index among the variables of its C array."""
        counts: dict[str, int] = {}
        refs = {}
        for v in self.variables:
            array = "Integer" if v.type == "Enumeration" else v.type
            refs[v.name] = counts.get(array, 0)
            counts[array] = refs[v.name] + 1
        return refs


def _c_name(name: str) -> str:
    return "v_" + "".join(ch if ch.isalnum() else "_" for ch in name)


def _config(toy: Toy, guid: str) -> str:
    refs = toy.refs()
    arrays = {"Real": [], "Integer": [], "Boolean": [], "String": []}
    lines = [f'#define GUID "{guid}"']
    for v in toy.variables:
        array = "Integer" if v.type == "Enumeration" else v.type
        default = {"Real": 0.0, "Integer": 1 if v.type == "Enumeration" else 0, "Boolean": 0, "String": ""}[array]
        start = default if v.start is None else v.start
        if array == "String":
            arrays[array].append(f'"{start}"')
        else:
            arrays[array].append(repr(float(start) if array == "Real" else int(start)))
        lines.append(f"#define {_c_name(v.name)} {refs[v.name]}")
    for array, letter, ctype in (("Real", "R", "double"), ("Integer", "I", "int"), ("Boolean", "B", "int"),
                                 ("String", "S", "char *")):
        values = arrays[array]
        lines.append(f"#define N{letter} {len(values)}")
        lines.append(f"static const {ctype} {letter}_START[{len(values) + 1}] = {{{', '.join([*values, '0'])}}};")
    return "\n".join(lines) + "\n"


def _model(toy: Toy) -> str:
    return ("#define R(n) (m->r[v_##n])\n#define I(n) (m->i[v_##n])\n#define B(n) (m->b[v_##n])\n"
            "#define S(n) (m->s[v_##n])\n"
            f"static void calc(Model *m) {{ (void)m; {toy.calc} }}\n"
            "static int step(Model *m, double t, double h) {\n"
            f"    (void)m; (void)t; (void)h; {toy.step} return fmi2OK;\n}}\n")


def model_description(toy: Toy, guid: str) -> str:
    """The toy's ``modelDescription.xml`` (FMI 2.0 Co-Simulation; every output ``initial="exact"``)."""
    refs = toy.refs()
    index = {v.name: k + 1 for k, v in enumerate(toy.variables)}
    inputs = [v.name for v in toy.variables if v.causality == "input"]
    enum = any(v.type == "Enumeration" for v in toy.variables)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName="{toy.name}" guid="{guid}" '
             'generationTool="tests/fmu/toys.py" variableNamingConvention="flat" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier="{toy.name}" canHandleVariableCommunicationStepSize="true"/>']
    if enum:
        lines += ['  <TypeDefinitions>', '    <SimpleType name="Mode"><Enumeration>',
                  '      <Item name="low" value="1"/><Item name="high" value="2"/>',
                  '    </Enumeration></SimpleType>', '  </TypeDefinitions>']
    if toy.step_size is not None:
        lines.append(f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="{toy.step_size!r}"/>')
    lines.append("  <ModelVariables>")
    for v in toy.variables:
        variability = {"parameter": ' variability="fixed"', "output": "", "input": ""}.get(v.causality, "")
        if v.type in ("Integer", "Boolean", "String", "Enumeration") and v.causality != "parameter":
            variability = ' variability="discrete"'
        initial = ' initial="exact"' if v.causality == "output" else ""
        value = v.start if v.start is not None else {"Real": 0.0, "Integer": 0, "Boolean": False, "String": "",
                                                     "Enumeration": 1}[v.type]
        if v.type == "Boolean":
            value = "true" if value in (True, 1, "true") else "false"
        start = f" start={quoteattr(str(value))}"
        declared = ' declaredType="Mode"' if v.type == "Enumeration" else ""
        lines.append(f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{refs[v.name]}" '
                     f'causality="{v.causality}"{variability}{initial}><{v.type}{declared}{start}/></ScalarVariable>')
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outputs = [v for v in toy.variables if v.causality == "output"]
    if outputs:
        lines.append("    <Outputs>")
        for v in outputs:
            deps = "" if v.depends is None else f' dependencies="{" ".join(str(index[d]) for d in v.depends)}"'
            lines.append(f'      <Unknown index="{index[v.name]}"{deps}/>')
        lines.append("    </Outputs>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    assert set(inputs) >= {d for v in outputs for d in (v.depends or ())}
    return "\n".join(lines) + "\n"


def build(toy: Toy, folder: Path, binaries: bool = True, platform: str = "linux64",
          description: str | None = None, entries: dict[str, bytes] | None = None) -> Path:
    """Compile ``toy`` and write ``folder/<name>.fmu``; ``binaries=False``: no binary;
    ``platform``: the folder under ``binaries/`` the library goes into; ``description``: another
    ``modelDescription.xml``; ``entries``: more zip entries (name -> bytes)."""
    folder = Path(folder)
    work = folder / f"{toy.name}.build"
    work.mkdir(parents=True, exist_ok=True)
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"toys/{toy.name}"))
    (work / "toy_config.h").write_text(_config(toy, guid))
    (work / "toy_model.c").write_text(_model(toy))
    library = work / f"{toy.name}.so"
    if binaries:
        subprocess.run([*find_compiler().split(), "-std=c99", "-O1", "-fPIC", "-shared", "-Wall", "-Werror",
                        "-Wno-unused-function", "-I", str(work), "-I", str(FMI_HEADER_DIR), "-o", str(library),
                        str(C_DIR / "toy_fmu.c")], check=True, capture_output=True)
    fmu = folder / f"{toy.name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", description if description is not None else model_description(toy, guid))
        if binaries:
            zf.write(library, f"binaries/{platform}/{toy.name}.so")
        for name, data in (entries or {}).items():
            zf.writestr(zipfile.ZipInfo(name), data)
    return fmu


def ssp(path: Path, fmus: dict[str, Path], connections: list[tuple[str, str, str, str]],
        bindings: dict[str, dict[str, tuple[str, object]]] | None = None, stop: float = 1.0,
        master: str | None = None, types: dict[tuple[str, str], str] | None = None) -> Path:
    """An SSP 1.0 archive: components ``{name: fmu}`` in that order, connections ``(from, output,
    to, input)``, ``bindings`` ``{component: {variable: (type, value)}}``, a default experiment
    ``0 .. stop`` and, if given, ``master`` as this project's annotation's attributes."""
    bindings = bindings or {}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
             'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="toys">',
             '  <ssd:System name="toys">', "    <ssd:Elements>"]
    for name, fmu in fmus.items():
        lines.append(f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu.name}">')
        if name in bindings:
            lines += ["        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>",
                      f'          <ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>']
            for var, (kind, value) in bindings[name].items():
                lines.append(f'            <ssv:Parameter name="{var}"><ssv:{kind} value={quoteattr(str(value))}/>'
                             "</ssv:Parameter>")
            lines += ["          </ssv:Parameters></ssv:ParameterSet>",
                      "        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"]
        lines.append("      </ssd:Component>")
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    lines += [f'      <ssd:Connection startElement="{a}" startConnector="{o}" endElement="{b}" endConnector="{i}"/>'
              for a, o, b, i in connections]
    lines += ["    </ssd:Connections>", "  </ssd:System>"]
    annotation = ""
    if master is not None:
        annotation = ('<ssd:Annotations><ssc:Annotation type="org.pneumatic-cosim.master">'
                      f'<master xmlns="https://github.com/pneumatic-cosim/ssp-master" {master}/>'
                      "</ssc:Annotation></ssd:Annotations>")
    lines += [f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop!r}">{annotation}</ssd:DefaultExperiment>',
              "</ssd:SystemStructureDescription>"]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", "\n".join(lines) + "\n")
        for fmu in dict.fromkeys(fmus.values()):
            zf.write(fmu, f"resources/{fmu.name}")
    return path


# -- the toys ------------------------------------------------------------------------------------

#: Counts its steps: Integer outputs only (``count``, and ``twice`` = 2 count), an Integer parameter.
COUNTER = Toy("Counter", (
    Var("increment", "Integer", "parameter", 1),
    Var("count", "Integer", "output", 0),
    Var("twice", "Integer", "output", 0),
), calc="I(twice) = 2 * I(count);", step="I(count) += I(increment);")

#: Signals of every type but Real from its step count: a Boolean, a String and an Enumeration.
SIGNALS = Toy("Signals", (
    Var("flag", "Boolean", "output", False),
    Var("word", "String", "output", "even"),
    Var("mode", "Enumeration", "output", 1),
), step="B(flag) = !B(flag); strcpy(S(word), B(flag) ? \"odd\" : \"even\"); I(mode) = B(flag) ? 2 : 1;")

#: Boolean, String, Enumeration and Integer inputs passed to its outputs (direct feedthrough).
PASSTHROUGH = Toy("Passthrough", (
    Var("b_in", "Boolean", "input", False),
    Var("s_in", "String", "input", ""),
    Var("e_in", "Enumeration", "input", 1),
    Var("n_in", "Integer", "input", 0),
    Var("b_out", "Boolean", "output", False, ("b_in",)),
    Var("s_out", "String", "output", "", ("s_in",)),
    Var("e_out", "Enumeration", "output", 1, ("e_in",)),
    Var("n_out", "Integer", "output", 0, ("n_in",)),
), calc="B(b_out) = B(b_in); strcpy(S(s_out), S(s_in)); I(e_out) = I(e_in); I(n_out) = I(n_in);")

#: x' = -k x, explicit Euler over each step: a Real output with no direct feedthrough.
DECAY = Toy("Decay", (
    Var("k", "Real", "parameter", 1.0),
    Var("x", "Real", "output", 1.0),
), step="R(x) += h * (-R(k) * R(x));")

#: y = g u + c at the current time: direct feedthrough (its dependencies left undeclared when
#: ``depends=None``: every input, as FMI 2.0 reads it).
GAIN = Toy("Gain", (
    Var("g", "Real", "parameter", 2.0),
    Var("c", "Real", "parameter", 0.0),
    Var("u", "Real", "input", 0.0),
    Var("y", "Real", "output", None, ("u",)),
), calc="R(y) = R(g) * R(u) + R(c);")

#: Integrates its input (no direct feedthrough): the end of a chain.
INTEGRATOR = Toy("Integrator", (
    Var("u", "Real", "input", 0.0),
    Var("x", "Real", "output", 0.0),
), step="R(x) += h * R(u);")

#: Ends itself: fmi2DoStep returns fmi2Discard with fmi2Terminated once t + h passes ``stop_at``.
TERMINATOR = Toy("Terminator", (
    Var("stop_at", "Real", "parameter", 0.35),
    Var("t_out", "Real", "output", 0.0),
), step="if (t + h > R(stop_at) + 1e-12) { m->terminated = 1; return fmi2Discard; } R(t_out) = t + h;")

#: Computes the step, then ends itself, as the Reference FMUs' Stair does: fmi2DoStep returns
#: fmi2Discard with fmi2Terminated once t + h reaches ``stop_at``, fmi2LastSuccessfulTime t + h.
FINISHER = Toy("Finisher", (
    Var("stop_at", "Real", "parameter", 0.3),
    Var("t_out", "Real", "output", 0.0),
), step="R(t_out) = t + h; if (t + h > R(stop_at) - 1e-12) { m->terminated = 1; m->time = t + h; "
        "return fmi2Discard; }")

#: Only an input: no outputs at all.
SINK = Toy("Sink", (
    Var("u", "Real", "input", 0.0),
), step="")
