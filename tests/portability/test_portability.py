"""The same bits on another machine: the goldens under a C library that differs in the last bit.

The nominal-bench goldens are chaotic: one last bit anywhere becomes another trajectory within
seconds (docs/model.md §5.1). Another CPU differs from this one exactly there: glibc picks FMA or
plain variants of its functions by CPU, NumPy its SIMD kernels. So the goldens are run here in a
subprocess under three perturbations at once, and must give the golden's bits:

* ``LD_PRELOAD`` of ``libm_shim.c``: every elementary function of the C library answers one call in
  about 1024 one ulp off (checked: the subprocess counts the answers it moved);
* ``GLIBC_TUNABLES`` hiding AVX, AVX2 and FMA from glibc, which then runs its other variants
  (they differ from the FMA ones in the last bit of some results: measured on this machine);
* ``NPY_DISABLE_CPU_FEATURES`` taking away every SIMD level NumPy would dispatch to on this CPU.

The Python controller (``master.compiled_controller: false``) is run too, over the first second,
against the golden's first samples.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

try:
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
except ImportError:  # NumPy 1.x
    from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__

from cosim.studies import golden
from fmu_plant.build import find_compiler

pytestmark = [pytest.mark.fmu, pytest.mark.slow]

HERE = Path(__file__).parent
SHIM = HERE / "libm_shim.c"

#: What the subprocess runs: every golden, the Python controller's first second of two, and a
#: probe that proves the shim is in effect (libm answers moved).
SCRIPT = textwrap.dedent(
    """
    import json, math, sys
    import numpy as np
    from cosim import scenario as sc
    from cosim.execution.run import run_scenario
    from cosim.studies import golden

    out = {}
    for path in golden.golden_scenarios():
        s = golden.golden_variant(path)
        result = run_scenario(s, None)
        ref = golden.read_trace(golden.GOLDEN_DIR / s.name / "trace.csv")
        out[s.name] = {
            "differs": [c for c in ref if not np.array_equal(result.trace[c], ref[c], equal_nan=True)],
            "metrics": {k: result.metrics[k] for k in ("energy", "mean_abs_error", "std_u", "mean_alpha")},
        }
    for stem in ("switching", "nominal-continuous"):
        path = next(p for p in golden.golden_scenarios() if p.stem == stem)
        data = golden.golden_variant(path).resolved()
        data["duration"] = 1.0
        data["master"] = {**data["master"], "compiled_controller": False}
        result = run_scenario(sc.from_data(data), None)
        ref = golden.read_trace(golden.GOLDEN_DIR / data["name"] / "trace.csv")
        n = result.trace["time"].size
        out[data["name"] + " (python controller, 1 s)"] = {
            "differs": [c for c in ref if not np.array_equal(result.trace[c], ref[c][:n], equal_nan=True)],
            "samples": n,
        }
    probe = [math.exp(i / 7000.0) for i in range(20000)]
    json.dump(out, open(sys.argv[1], "w"))
    """
)


def _perturbed_env(shim: Path, report: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["LD_PRELOAD"] = f"{shim} {env['LD_PRELOAD']}" if env.get("LD_PRELOAD") else str(shim)
    env["LIBM_SHIM_REPORT"] = str(report)
    env["GLIBC_TUNABLES"] = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"
    found = " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))
    if found:  # every SIMD level NumPy would dispatch to on this CPU: the baseline kernels instead
        env["NPY_DISABLE_CPU_FEATURES"] = found
    return env


@pytest.fixture(scope="module")
def shim(tmp_path_factory) -> Path:
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("the libm shim is loaded with LD_PRELOAD, which needs Linux with glibc")
    lib = tmp_path_factory.mktemp("shim") / "libm_shim.so"
    subprocess.run([*find_compiler().split(), "-O2", "-fPIC", "-shared", "-o", str(lib), str(SHIM), "-ldl", "-lm"],
                   check=True)
    return lib


def test_the_shim_moves_libm_answers(shim, tmp_path):
    """The shim has teeth: a computation through the C library changes under it."""
    code = "import math; print(' '.join(math.exp(i / 7000.0).hex() for i in range(20000)))"
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    report = tmp_path / "report.txt"
    moved = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env=_perturbed_env(shim, report)).stdout
    assert plain != moved
    calls, n_moved = map(int, report.read_text().split())
    assert calls >= 20000 and 5 <= n_moved <= 60  # one in 1024 of 20000


def test_goldens_are_the_same_bits_under_another_libm(shim, tmp_path):
    report, result = tmp_path / "report.txt", tmp_path / "result.json"
    subprocess.run([sys.executable, "-c", SCRIPT, str(result)], check=True, env=_perturbed_env(shim, report),
                   cwd=tmp_path, timeout=600)
    calls, moved = map(int, report.read_text().split())
    assert moved > 0, f"the shim moved none of {calls} answers: it was not in effect"
    out = json.loads(result.read_text())
    assert len(out) == len(golden.golden_scenarios()) + 2
    problems = {name: r["differs"] for name, r in out.items() if r["differs"]}
    assert not problems, f"not the golden's bits under the perturbed libm: {problems}"
    for name, r in out.items():
        if "metrics" in r:
            ref = json.loads((golden.GOLDEN_DIR / name / "metrics.json").read_text())
            for key, value in r["metrics"].items():
                assert value == ref[key], (name, key, value, ref[key])


def test_the_portable_functions_do_not_call_the_c_library(tmp_path):
    """Every FMU's and library's C reaches no transcendental function of the C library: the
    generated equations call the portable twins (fmu_plant.codegen.portable_calls)."""
    from cosim.fmus import build_all
    from fmu_plant import codegen

    fmus = build_all()
    root = fmus["ElectropneumaticBench"].parent / "ElectropneumaticBench" / "fmu" / "sources"
    text = (root / "ElectropneumaticBench_equations.c").read_text()
    assert "pm_exp(" in text and "pm_tanh(" in text
    assert codegen.portable_calls(text) == text  # nothing left to replace
    with pytest.raises(ValueError, match="pow"):
        codegen.portable_calls("#include <math.h>\nreturn pow(a, b);\n")
    for model_id, fmu in fmus.items():
        for lib in (fmu.parent / model_id / "fmu" / "binaries").rglob("*.so"):
            undefined = set(subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True,
                                           text=True, check=True).stdout.split())
            left = undefined & {"exp", "tanh", "pow", "sin", "cos", "log", "cbrt", "expm1"}
            assert not left, f"{lib.name} imports {sorted(left)} from the C library"


def test_the_sums_of_the_metrics_do_not_use_blas():
    """The energy's sum of squares is NumPy's pairwise sum, not BLAS's dot (whose kernels, chosen
    by CPU, add in other orders): the same value as a left-to-right pairwise reduction gives."""
    from cosim.execution.recorder import MetricSums

    u = np.random.default_rng(3).standard_normal(100_003)
    sums = MetricSums()
    sums.add(u, u, u)
    assert sums.sum_u2 == float(np.add.reduce(u * u))
