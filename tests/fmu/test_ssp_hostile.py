"""Issue 25's hostile SSP archives: each case failed before (a traceback, a bomb unpacked, a start
time ignored); now one line naming the archive and what is wrong, exit 2, or the run it asks for."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.execution import ssp
from cosim.scenario import DEFAULT_SCENARIO, load

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def archive(fmus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ssp") / "paper.ssp"
    scenario = load(DEFAULT_SCENARIO).model_copy(update={"duration": 0.02})
    ssp.export_ssp(scenario, out, fmus)
    return out


def rewritten(archive: Path, folder: Path, edit, extra: dict[str, bytes] | None = None) -> Path:
    """A copy of ``archive`` whose SystemStructure.ssd is ``edit(text)``, with ``extra`` entries."""
    out = folder / "edited.ssp"
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            dst.writestr(info, data)
        for name, data in (extra or {}).items():
            dst.writestr(name, data)
    return out


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def binding(name: str, kind: str, value: str):
    return lambda text: re.sub(rf'(<ssv:Parameter name="{name}"><ssv:{kind} value=")[^"]*', rf"\g<1>{value}", text,
                               count=1)


def experiment(attribute: str, value: str):
    return lambda text: re.sub(rf'{attribute}="[^"]*"', f'{attribute}="{value}"', text, count=1)


@pytest.mark.parametrize(("edit", "expected"), [
    (experiment("stopTime", "abc"), "stopTime: 'abc' is not a number"),
    (experiment("startTime", "x"), "startTime: 'x' is not a number"),
    (experiment("stopTime", "-1"), "stopTime -1.0 must be after startTime 0.0"),
    (experiment("stopTime", "1e9"), "more than the 1e+10 a run may have"),
    (lambda t: re.sub(r'step="[^"]*"', 'step="0"', t, count=1), "step must be > 0 s (got 0.0)"),
    (lambda t: re.sub(r'step="[^"]*"', 'step="1e-300"', t, count=1), "more than the 1e+10 a run may have"),
    (lambda t: re.sub(r'order="[^"]*"', 'order="foo"', t, count=1), "order must be one of gauss-seidel, jacobi"),
    (lambda t: t.replace('name="bench"', 'name="controller"', 1), "two components are named 'controller'"),
    # bindings, checked against the FMU before the run (each was a failed run, exit 1, with a folder,
    # or a value cut to a C int: 1e30 set the law type 1073741824)
    (lambda t: t.replace('<ssv:Parameter name="k1">', '<ssv:Parameter name="k_nope">'),
     "component 'controller': the binding 'k_nope' is not a parameter or an input of SlidingModeController.fmu"),
    (binding("k1", "Real", "NaN"), "the binding 'k1': nan is not a finite number"),
    (binding("k1", "Real", "1e999"), "the binding 'k1': inf is not a finite number"),
    (binding("type", "Integer", "1" + "0" * 30), f"the binding 'type': {10**30} is not an Enumeration"),
    (binding("seed", "Integer", str(2**32 + 1)), "the binding 'seed': 4294967297 is not an Integer"),
    (lambda t: re.sub(r'<ssv:Parameter name="type"><ssv:Integer value="[^"]*"',
                      '<ssv:Parameter name="type"><ssv:Real value="2.5"', t),
     "the binding 'type': 2.5 is not an Enumeration"),
])
def test_a_bad_archive_is_one_line_and_runs_nothing(archive, tmp_path, edit, expected):
    bad = rewritten(archive, tmp_path, edit)
    proc = cosim("run", str(bad), "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "edited.ssp" in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_a_zip_bomb_inside_an_inner_fmu_is_refused_before_unpacking(archive, tmp_path):
    inner = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(inner, "w", zipfile.ZIP_DEFLATED) as zf, \
            zf.open("binaries/zeros.bin", "w", force_zip64=True) as f:
        block = bytes(1 << 24)
        for _ in range(70):  # 1.17 GB of zeros, about 1 MB compressed
            f.write(block)
    bad = rewritten(archive, tmp_path, lambda t: t, {"resources/bomb.fmu": inner.read_bytes()})
    assert bad.stat().st_size < 20e6
    proc = cosim("run", str(bad), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "with the FMUs inside it, unpacks to more than" in proc.stderr and "bomb.fmu" in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_the_start_time_is_the_runs_first_time(archive, tmp_path):
    shifted = rewritten(archive, tmp_path, lambda t: experiment("stopTime", "45.02")(experiment("startTime", "45")(t)))
    result = ssp.run_ssp(shifted)
    assert result.ok, result.error
    time = result.trace["time"]
    assert time[0] == 45.0 and abs(time[-1] - 45.02) < 1e-9 and result.metrics["steps"] == 100
    # the reference FMU evaluates the paper's reference at t = 45 s, not at 0
    plain = ssp.run_ssp(archive)
    assert result.trace["reference.y_ref"][0] != plain.trace["reference.y_ref"][0]


def limited_memory() -> None:
    """Before the fix the archive below was read without end: MemoryError, not the machine's memory."""
    import resource

    resource.setrlimit(resource.RLIMIT_DATA, (4 * 2**30, 4 * 2**30))


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_device_named_as_the_archive_is_one_line_and_reads_nothing(tmp_path, device):
    # zipfile reads a character device to its end looking for the zip's directory: /dev/zero took
    # the memory until the kernel killed the command (adversarial pass, issue 25)
    (tmp_path / "device.ssp").symlink_to(device)
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", "device.ssp", "--out", "out"], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120, preexec_fn=limited_memory)
    assert proc.returncode == 2, proc.stderr[-500:]
    assert proc.stderr.splitlines() == ["cosim: device.ssp: not an SSP archive: not a regular file"]
    assert not (tmp_path / "out").exists()
    with pytest.raises(ssp.SSPError, match="not a regular file"):
        ssp.run_ssp(tmp_path / "device.ssp")


@pytest.mark.parametrize("entry", ["/tmp/absolute-entry", "../../up-entry"])
def test_an_inner_fmu_with_an_entry_outside_its_folder_is_refused_before_the_run(archive, tmp_path, entry):
    # FMPy refused the absolute one while loading: a failed run with a run folder, not a refused input
    import io

    member = "resources/PaperReference.fmu"
    with zipfile.ZipFile(archive) as z:
        original = z.read(member)
    inner = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(original)) as src, zipfile.ZipFile(inner, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        dst.writestr(entry, b"x")
    bad = tmp_path / "edited.ssp"
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, inner.getvalue() if info.filename == member else src.read(info))
    proc = cosim("run", str(bad), "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    [line] = proc.stderr.splitlines()
    assert "edited.ssp: component 'reference' (PaperReference.fmu): the entry" in line
    assert "is outside the FMU's folder" in line
    assert not (tmp_path / "out").exists()
