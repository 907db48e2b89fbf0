"""The Reference FMUs in `cosim run FILE.ssp`, each against FMPy's ``simulate_fmu`` at the same step.

    python tools/reference_fmus.py FOLDER [--out results/reference-fmus]

FOLDER holds the Reference FMUs (modelica/Reference-FMUs, built from their sources with
``cmake -D FMI_VERSION=2 -D WITH_FMUSIM=OFF .. && make``: the ``fmus/`` of the build). Each is put
alone in an SSP 1.0 archive with only its default experiment (no annotation of this project), run
by ``python -m cosim run X.ssp`` (``--step 0.01`` where its default experiment gives no step) and
compared with FMPy's ``simulate_fmu`` (``fmi_type="CoSimulation"``, the output interval the step):
the status, the step taken and where from, the rows and times, and each output's largest
difference (FMPy records no String output). Prints the table of docs/model.md §5.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
from fmpy import read_model_description, simulate_fmu

#: A system of one component, with only the FMU's default experiment (no annotation of this project).
SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="{name}"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="{name}"><ssd:Elements>
    <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="resources/{name}.fmu"/>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="{start}" stopTime="{stop}"/>
</ssd:SystemStructureDescription>
"""
#: The step where an FMU's default experiment gives none (s).
STEP = 0.01


def largest_difference(ours: np.ndarray, theirs: np.ndarray) -> float:
    """The largest difference of two columns of numbers (booleans as 0/1), or 0/nan for text."""
    if ours.dtype.kind in "fiub" and theirs.dtype.kind in "fiub":
        return float(np.max(np.abs(ours.astype(float) - theirs.astype(float)))) if len(ours) else 0.0
    same = all(str(a) == (b.decode() if isinstance(b, bytes) else str(b)) for a, b in zip(ours, theirs))
    return 0.0 if same else float("nan")


def compare(fmu: Path, out: Path) -> str:
    """One row of the table: ``fmu`` run alone by ``cosim run`` and by FMPy."""
    name = fmu.stem
    md = read_model_description(str(fmu))
    de = md.defaultExperiment
    start, stop = float(de.startTime or 0), float(de.stopTime)
    step = float(de.stepSize) if de.stepSize else STEP
    archive = out / f"{name}.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(name=name, start=start, stop=stop))
        zf.write(fmu, f"resources/{name}.fmu")
    folder = out / f"run-{name}"
    command = [sys.executable, "-m", "cosim", "run", str(archive), "--out", str(folder)]
    proc = subprocess.run(command + ([] if de.stepSize else ["--step", str(step)]), capture_output=True, text=True)
    if proc.returncode != 0:
        return f"| {name} | exit {proc.returncode}: {proc.stderr.strip()} | - |"
    m = json.loads((folder / "metrics.json").read_text())
    trace = pd.read_csv(folder / m["trace"]) if m["trace"].endswith(".csv") else pd.read_parquet(folder / m["trace"])
    ref = simulate_fmu(str(fmu), start_time=start, stop_time=stop, step_size=step, output_interval=step,
                       fmi_type="CoSimulation")
    n = min(len(trace), len(ref))
    same_times = np.array_equal(trace["time"].to_numpy()[:n], ref["time"][:n])
    differences = []
    for output in (v.name for v in md.modelVariables if v.causality == "output"):
        ours = trace[f"{name}.{output}"].to_numpy()[:n]
        if output not in ref.dtype.names:
            differences.append(f"{output}: in the trace, FMPy records no String")
            continue
        differences.append(f"{output}: {largest_difference(ours, np.asarray(ref[output][:n])):g}")
    return (f"| {name} | {m['status']}, {m['steps']} steps of {m['step']} s ({m['step_from']}), {m['trace']}, "
            f"{len(trace)} rows | FMPy {len(ref)} rows, the same times: {same_times}; {'; '.join(differences)} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmus", help="the folder of the built Reference FMUs (fmus/ of their CMake build)")
    parser.add_argument("--out", default="results/reference-fmus", help="where the archives and runs go")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("| model | cosim run X.ssp | against FMPy's simulate_fmu, same step |")
    print("|---|---|---|")
    for fmu in sorted(Path(args.fmus).glob("*.fmu")):
        print(compare(fmu, out), flush=True)


if __name__ == "__main__":
    main()
