"""The misbehaving FMU of tests/fmu/c/faulty_fmu.c (``y = x + t``), built for one fault: the tests of
the supervised run (tests/fmu/test_foreign_fmus.py) and the adversarial pass (tools/adversarial_pass.py)
both build it here. The fault codes are listed at the top of faulty_fmu.c."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

SOURCE = Path(__file__).parent / "c" / "faulty_fmu.c"

#: Its model description; ``deps`` are y's direct dependencies ("" none, "1" on x: a feedthrough).
MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="faulty" guid="{{faulty-{fault}}}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="faulty" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies="{deps}"/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def description(fault: int, deps: str = "") -> str:
    """The model description of the FMU built for ``fault``."""
    return MODEL_DESCRIPTION.format(fault=fault, deps=deps)


def build(path: Path, fault: int, fault_step: int, text: str | None = None, platform: str | None = "linux64") -> Path:
    """The FMU at ``path`` with ``fault`` at step ``fault_step`` (its binary beside it, ``.so``); ``text``
    another model description, ``platform`` None for an FMU without binaries."""
    binary = path.with_suffix(".so")
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", f"-DFAULT={fault}", f"-DFAULT_STEP={fault_step}",
                    "-o", str(binary), str(SOURCE)], check=True, capture_output=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", text or description(fault))
        if platform:
            zf.write(binary, f"binaries/{platform}/faulty.so")
    return path
