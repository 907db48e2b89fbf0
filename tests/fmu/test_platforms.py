"""The FMUs on the platforms FMI tools run on (fmu_plant.platforms, docs/model.md §3).

* Every FMU carries ``binaries/win64/<id>.dll`` beside ``binaries/linux64/<id>.so`` where MinGW-w64
  is installed; the DLL exports exactly the FMI 2.0 API and imports only Windows' own DLLs; without
  the cross compiler the build gives the same archive minus ``binaries/win64`` (the same
  ``modelDescription.xml``) and says once how to add it.
* Each DLL runs under Wine as a Windows tool loads it: ``tests/fmu/c/fmi2_driver.c``, cross-compiled,
  drives all four FMUs in one Wine process (LoadLibrary, fmi2Instantiate with the GUID and a
  ``file://`` resource location, setup, initialisation, a doStep loop with moving inputs, an FMU
  state saved and restored, free); the same driver compiled for Linux drives the ``.so`` files
  with the same plans, and every output of every step is the same bits on both.
* ``fmpy compile`` (FMPy's CMake build, what a macOS or Linux-on-ARM user runs) rebuilds each FMU's
  binary from its ``sources/`` alone, and the rebuilt binary's outputs are the shipped one's bits.

The Wine tests skip, with the reason, only where Wine cannot run: not installed and not root to
install it (tools/install-system-deps.sh installs MinGW-w64 and Wine as root; CI runs it).
"""

from __future__ import annotations

import functools
import logging
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu

from cosim.fmus import build_all
from fmu_plant import build, platforms

from .conftest import INSTALL_SCRIPT, ROOT

pytestmark = pytest.mark.fmu
DRIVER = Path(__file__).parent / "c" / "fmi2_driver.c"
MODEL_IDS = ("ElectropneumaticBench", "LoadForcePID", "PaperReference", "SlidingModeController")
#: Every function of the FMI 2.0 API, as its header declares them.
FMI2_API = frozenset(re.findall(r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+);",
                                (build.FMI_HEADER_DIR / "fmi2Functions.h").read_text()))


def _wine_loader() -> str | None:
    """Debian's ``wine64`` puts its loader in /usr/lib/wine, not on PATH (``dpkg -L wine64``)."""
    for candidate in (os.environ.get("WINE"), shutil.which("wine64"), "/usr/lib/wine/wine64", shutil.which("wine")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


@functools.cache
def _install_attempt() -> str:
    """Run tools/install-system-deps.sh (once) where Wine or MinGW-w64 is missing and this is root;
    returns why they could not be installed, or ``""``."""
    if _wine_loader() is not None and platforms.cross_compiler() is not None:
        return ""
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        return f"not root: as root, {INSTALL_SCRIPT} installs wine64 and {platforms.MINGW_PACKAGE}"
    result = subprocess.run(["sh", str(INSTALL_SCRIPT)], capture_output=True, text=True, check=False)
    if result.returncode != 0:  # no package registry here (CI runs the script first, and fails with it)
        return f"{INSTALL_SCRIPT} failed: {(result.stderr.strip().splitlines() or ['no message'])[-1]}"
    return ""


@pytest.fixture(scope="session")
def win64_fmus() -> dict[str, Path]:
    """The four FMUs of build/fmus (reused from the cache), each with its win64 DLL."""
    why = _install_attempt()
    if platforms.cross_compiler() is None:
        pytest.skip(f"MinGW-w64 ({platforms.MINGW_CC}) is not installed: {why}")
    return build_all(ROOT / "build" / "fmus")


@pytest.fixture(scope="session")
def wine_loader() -> str:
    why = _install_attempt()
    loader = _wine_loader()
    if loader is None:
        pytest.skip(f"Wine (Debian's wine64) is not installed: {why}")
    return loader


def _members(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_each_fmu_carries_win64_beside_linux64(win64_fmus, model_id):
    binaries = sorted(n for n in _members(win64_fmus[model_id]) if n.startswith("binaries/"))
    assert binaries == [f"binaries/linux64/{model_id}.so", f"binaries/win64/{model_id}.dll"]


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_dll_exports_exactly_the_fmi2_api_and_imports_only_system_dlls(win64_fmus, tmp_path, model_id):
    dll = tmp_path / f"{model_id}.dll"
    dll.write_bytes(_members(win64_fmus[model_id])[f"binaries/win64/{model_id}.dll"])
    tables = platforms.pe_tables(dll)
    assert len(FMI2_API) == 44  # the header read as expected
    assert tables.machine == 0x8664 and set(tables.exports) == FMI2_API and tables.unnamed_exports == 0
    assert platforms.non_system_dlls(tables) == [] and tables.delay_imports == 0, tables.imports
    assert "KERNEL32.dll" in tables.imports
    # the reader against binutils' own
    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    if objdump:
        text = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
        assert tuple(re.findall(r"DLL Name: (\S+)", text)) == tables.imports
        table = text.split("[Ordinal/Name Pointer] Table", 1)[1]
        assert set(re.findall(r"^\s+\[\s*\d+\] (\w+)$", table, re.M)) == set(tables.exports)


def test_pe_reader_refuses_what_is_not_a_pe_image(win64_fmus, tmp_path):
    so = tmp_path / "x.so"
    so.write_bytes(_members(win64_fmus["LoadForcePID"])["binaries/linux64/LoadForcePID.so"])
    with pytest.raises(ValueError, match="not a PE file"):
        platforms.pe_tables(so)


# ----------------------------------------------------------------------------------------------
# One C driver, two platforms: the plans it runs and how it is run
# ----------------------------------------------------------------------------------------------

H = 2e-4  # the paper's macro step


def _bits(x: float) -> str:
    return struct.pack(">d", x).hex()


class Plan:
    """The commands of one FMU's run for the driver; ``rows`` names the ``o`` line each ``get`` prints."""

    def __init__(self, name: str, model_id: str, md, outputs: tuple[str, ...]) -> None:
        self.name, self.model_id, self.md, self.outputs = name, model_id, md, outputs
        self.vars = {v.name: v for v in md.modelVariables}
        self.lines: list[str] = []
        self.rows: list[tuple[str, int]] = []
        self.saved_at: int | None = None
        self.every = 1  # a get after every this many steps

    def set(self, **values: float) -> None:
        for name, x in values.items():
            v = self.vars[name]
            if v.type in ("Integer", "Enumeration"):
                self.lines.append(f"int {v.valueReference} {int(x)}")
            else:
                self.lines.append(f"real {v.valueReference} {_bits(float(x))}")

    def start(self, **parameters: float) -> None:
        self.set(**parameters)
        self.lines += [f"setup {_bits(0.0)}", "init"]

    def step(self, k: int, h: float, label: str = "run", record: bool = True) -> None:
        self.lines.append(f"step {_bits(k * h)} {_bits(h)}")  # time as a step counter times the step
        if record:
            self.lines.append("get " + " ".join(str(self.vars[n].valueReference) for n in self.outputs))
            self.rows.append((label, k))

    def run(self, steps: range, h: float, inputs, label: str = "run", every: int = 1, save_at: int | None = None):
        self.every = every
        for k in steps:
            if k == save_at:
                self.lines.append("save")
                self.saved_at = k
            if inputs:
                self.set(**inputs(k * h))
            self.step(k, h, label, record=(k + 1) % every == 0)

    def replay(self, n: int, h: float, inputs) -> None:
        """Restore the saved state and step again from there: the rows must repeat."""
        self.lines.append("restore")
        self.run(range(self.saved_at, self.saved_at + n), h, inputs, label="replay", every=self.every)


def _bench_inputs(t: float) -> dict[str, float]:
    """Both valves fully open one way, then the other (the load cylinder pushing with the main one:
    the carriage meets both end stops), then slow small commands (the LuGre friction sticks and
    slips at each reversal) against a moving load valve."""
    if t < 1.0:
        u = 10.0 if t < 0.5 else -10.0
        return {"u": u, "u_load": -u}
    return {"u": 1.2 * math.sin(2 * math.pi * 1.5 * t), "u_load": 1.5 * math.sin(2 * math.pi * 0.5 * t)}


def _pid_inputs(t: float) -> dict[str, float]:
    """A reference beyond the output limit for 0.3 s (saturation, anti-windup), then tracking."""
    F_ref = 2000.0 if t < 0.3 else 300.0 * math.sin(2 * math.pi * 2 * t)
    F_meas = 250.0 * math.sin(2 * math.pi * 2 * t - 0.3) + 20.0 * math.sin(2 * math.pi * 37 * t)
    return {"F_ref": F_ref, "F_meas": F_meas}


def _controller_inputs(t: float) -> dict[str, float]:
    """A moving measurement (with the velocity and acceleration ideal sensing reads) and chamber
    pressures around the balance, tracking a sine reference."""
    w, w2 = 2 * math.pi * 0.5, 2 * math.pi * 7
    return {"y": 0.02 * math.sin(w * t) + 0.001 * math.sin(w2 * t),
            "v": 0.02 * w * math.cos(w * t) + 0.001 * w2 * math.cos(w2 * t),
            "a": -0.02 * w * w * math.sin(w * t) - 0.001 * w2 * w2 * math.sin(w2 * t),
            "p_P": 5.3e5 + 1e5 * math.sin(w * t + 0.5), "p_N": 5.3e5 - 1e5 * math.sin(w * t + 0.5),
            "y_ref": 0.021 * math.sin(w * t), "dy_ref": 0.021 * w * math.cos(w * t),
            "ddy_ref": -0.021 * w * w * math.sin(w * t), "dddy_ref": -0.021 * w ** 3 * math.cos(w * t)}


BENCH_OUT = ("y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext", "u_eff", "u_load_eff", "z", "F_f")
CONTROLLER_OUT = ("u", "alpha", "sigma", "sigma_dot", "v_hat", "a_hat")


def plans(fmus: dict[str, Path]) -> list[Plan]:
    """Inputs that exercise each FMU, 2 s each at the macro step (the reference over its 60 s)."""
    md = {m: read_model_description(str(fmus[m])) for m in MODEL_IDS}
    n, replay = 10000, 1000
    out: list[Plan] = []
    for name, flow, friction in (("bench-iso-lugre", 1, 1), ("bench-polynomial-tanh", 0, 0)):
        p = Plan(name, "ElectropneumaticBench", md["ElectropneumaticBench"], BENCH_OUT)
        p.start(flow_model=flow, friction_model=friction, F_c=100.0, F_s=200.0, tau_valve=1.5e-3, u_db=0.2)
        p.run(range(n), H, _bench_inputs, save_at=6000)
        p.replay(replay, H, _bench_inputs)
        out.append(p)
    p = Plan("pid", "LoadForcePID", md["LoadForcePID"], ("u_load", "e"))
    p.start(Kd=2e-4, T_f=2e-3)
    p.run(range(n), H, _pid_inputs, save_at=2000)
    p.replay(replay, H, _pid_inputs)
    out.append(p)
    p = Plan("reference", "PaperReference", md["PaperReference"], ("y_ref", "dy_ref", "ddy_ref", "dddy_ref", "F_ref"))
    p.start(F_phase=0.3, F_offset=20.0)
    p.run(range(30000), 2e-3, None, every=10, save_at=15000)
    p.replay(2000, 2e-3, None)
    out.append(p)
    for name, law, sensing in (("controller-switching-differentiator", 2, 1), ("controller-continuous-linear", 3, 2)):
        p = Plan(name, "SlidingModeController", md["SlidingModeController"], CONTROLLER_OUT)
        p.start(type=law, sensing=sensing, y_noise=1e-5, p_noise=200.0, y_quant=1e-6, seed=7,
                delay_samples=1 if law == 3 else 0)
        p.run(range(n), H, _controller_inputs, save_at=5000)
        p.replay(replay, H, _controller_inputs)
        out.append(p)
    return out


def compile_driver(cc: str, exe: Path) -> Path:
    windows = exe.suffix == ".exe"
    subprocess.run([*cc.split(), "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2",
                    "-I", str(build.FMI_HEADER_DIR), str(DRIVER), "-o", str(exe),
                    *(("-static", "-static-libgcc") if windows else ("-ldl",))], check=True)
    return exe


def _windows_path(path: Path) -> str:
    """The path of a file as a Windows program under Wine sees it (drive Z: is the root)."""
    return "Z:" + str(path.resolve()).replace("/", "\\")


def driver_arguments(plan_list: list[Plan], folders: dict[str, Path], plan_dir: Path, windows: bool) -> list[str]:
    args = []
    for plan in plan_list:
        folder = folders[plan.model_id]
        platform, suffix = ("win64", ".dll") if windows else ("linux64", ".so")
        library = folder / "binaries" / platform / f"{plan.model_id}{suffix}"
        plan_file = plan_dir / f"{plan.name}.plan"
        resources = (folder / "resources").resolve()
        uri = "file:///" + _windows_path(resources).replace("\\", "/") if windows else resources.as_uri()
        args += [_windows_path(library) if windows else str(library), plan.md.guid, uri,
                 _windows_path(plan_file) if windows else str(plan_file)]
    return args


def parse_output(stdout: str) -> dict[str, list[list[float] | str]]:
    """``{plan name: rows}``: each ``o`` line as its floats, each ``s`` line (a step's status) as text."""
    runs: dict[str, list] = {}
    rows: list = []
    for line in stdout.splitlines():
        word, _, rest = line.partition(" ")
        if word == "fmu":
            rows = runs.setdefault(re.split(r"[\\/]", rest)[-1].removesuffix(".plan"), [])
        elif word == "o":
            rows.append([float.fromhex(x) for x in rest.split()])
        elif word == "s":
            rows.append(line)
        else:
            raise AssertionError(f"unexpected driver output: {line!r}")
    return runs


PLAN_NAMES = ("bench-iso-lugre", "bench-polynomial-tanh", "pid", "reference", "controller-switching-differentiator",
              "controller-continuous-linear")


@pytest.fixture(scope="session")
def wine(wine_loader, tmp_path_factory):
    """Run a Windows program under Wine in a prefix of this session (its first start creates it,
    a few seconds), quiet; the prefix's wineserver is stopped at the end."""
    env = {**os.environ, "WINEPREFIX": str(tmp_path_factory.mktemp("wineprefix")), "WINEDEBUG": "-all",
           "WINEDLLOVERRIDES": "mscoree,mshtml="}  # no Mono or Gecko installer: console programs only

    server = Path(wine_loader).with_name("wineserver")
    server_cmd = str(server) if server.exists() else "wineserver"
    # one server for the session (it would exit 3 s after each program and start again with the
    # next), and the prefix created first with no pipe to inherit: the Windows services it starts
    # live as long as the server and would hold a test's stdout open
    server_proc = subprocess.Popen([server_cmd, "-p"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    subprocess.run([wine_loader, "wineboot", "--init"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   timeout=120, check=True)

    def run(args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
        return subprocess.run([wine_loader, *args], capture_output=True, text=True, env=env, timeout=timeout,
                              check=False)

    yield run
    subprocess.run([server_cmd, "-k"], env=env, capture_output=True, timeout=60, check=False)
    server_proc.wait(timeout=60)


@pytest.fixture(scope="module")
def driven(win64_fmus, wine, tmp_path_factory) -> dict:
    """Every plan run by the Linux driver on the ``.so`` files and by the Windows driver, in one
    Wine process, on the DLLs: ``{"linux64": rows by plan, "win64": ..., "plans": {name: Plan}}``."""
    tmp = tmp_path_factory.mktemp("driver")
    plan_list = plans(win64_fmus)
    assert tuple(p.name for p in plan_list) == PLAN_NAMES
    for plan in plan_list:
        (tmp / f"{plan.name}.plan").write_text("\n".join(plan.lines) + "\n")
    folders = {m: Path(extract(str(win64_fmus[m]), str(tmp / m))) for m in MODEL_IDS}
    native = compile_driver(build.find_compiler(), tmp / "fmi2_driver")
    windows = compile_driver(platforms.cross_compiler(), tmp / "fmi2_driver.exe")
    linux_run = subprocess.run([str(native), *driver_arguments(plan_list, folders, tmp, windows=False)],
                               capture_output=True, text=True, timeout=300, check=False)
    assert linux_run.returncode == 0, linux_run.stderr[-2000:]
    wine_run = wine([str(windows), *driver_arguments(plan_list, folders, tmp, windows=True)])
    assert wine_run.returncode == 0, wine_run.stderr[-2000:]
    # the FMUs' messages (the bench leaving its operating domain) are the same text on both; Wine
    # says a word of its own on stderr as it creates the prefix
    def messages(stderr: str) -> list[str]:
        return [line for line in stderr.replace("\r\n", "\n").splitlines() if line.startswith("log ")]

    assert messages(wine_run.stderr) == messages(linux_run.stderr) != []
    return {"linux64": parse_output(linux_run.stdout), "win64": parse_output(wine_run.stdout),
            "plans": {p.name: p for p in plan_list}}


def _values(rows: list, plan: Plan, label: str = "run") -> np.ndarray:
    """The recorded outputs of ``rows`` whose ``get`` was labelled ``label``, one column per output."""
    values = [r for r in rows if not isinstance(r, str)]
    assert len(values) == len(plan.rows)
    return np.array([v for v, (lab, _) in zip(values, plan.rows) if lab == label])


@pytest.mark.parametrize("name", PLAN_NAMES)
def test_the_win64_dll_under_wine_gives_the_linux64_bits(driven, name):
    """Every output of every step, and each step's status, the same bits on both platforms."""
    linux, windows = driven["linux64"][name], driven["win64"][name]
    assert len(windows) == len(linux) > 0
    plan = driven["plans"][name]
    a, b = (np.concatenate([_values(rows, plan), _values(rows, plan, "replay")]) for rows in (linux, windows))
    assert a.tobytes() == b.tobytes(), f"{name}: max |difference| {np.max(np.abs(a - b)):.3g}"
    assert [r for r in linux if isinstance(r, str)] == [r for r in windows if isinstance(r, str)]
    print(f"{name}: {a.size} values over {len(a)} steps (the replay after fmi2SetFMUstate too), bit-identical")


@pytest.mark.parametrize("platform", ["linux64", "win64"])
@pytest.mark.parametrize("name", PLAN_NAMES)
def test_fmu_state_round_trip_repeats_the_steps(driven, platform, name):
    """fmi2GetFMUstate, more steps, fmi2SetFMUstate, the same steps again: the same bits."""
    plan = driven["plans"][name]
    values = [r for r in driven[platform][name] if not isinstance(r, str)]
    run = {k: v for (label, k), v in zip(plan.rows, values) if label == "run"}
    replay = [(k, v) for (label, k), v in zip(plan.rows, values) if label == "replay"]
    assert len(replay) > 100 and all(np.array(v).tobytes() == np.array(run[k]).tobytes() for k, v in replay)


def test_the_plans_exercise_each_fmu(driven):
    """The inputs reach what the FMUs are for: both end stops, the LuGre friction sticking, the
    PID's saturation, the controller's laws switching, the reference's segments."""
    out, p = driven["linux64"], driven["plans"]
    y_stop = 0.072
    for name in ("bench-iso-lugre", "bench-polynomial-tanh"):
        bench = dict(zip(BENCH_OUT, _values(out[name], p[name]).T))
        assert bench["y"].max() > y_stop and bench["y"].min() < -y_stop, name  # in contact with both stops
        moving = bench["v"][5000:]  # the small commands after 1 s
        assert np.count_nonzero(np.diff(np.sign(moving))) >= 2, name  # velocity reversals
    lugre = dict(zip(BENCH_OUT, _values(out["bench-iso-lugre"], p["bench-iso-lugre"]).T))
    assert np.abs(lugre["z"]).max() > 1e-4 and np.abs(lugre["F_f"]).max() > 150.0  # bristles; beyond F_c = 100 N
    tanh = dict(zip(BENCH_OUT, _values(out["bench-polynomial-tanh"], p["bench-polynomial-tanh"]).T))
    assert np.all(tanh["z"] == 0.0) and np.abs(tanh["F_f"]).max() <= 100.0
    u_load = _values(out["pid"], p["pid"])[:, 0]
    assert u_load.max() == 10.0 and len(np.unique(u_load)) > 1000  # saturated, then tracking
    reference = _values(out["reference"], p["reference"])
    assert len(np.unique(reference[:, 0])) > 1000 and np.ptp(reference[:, 4]) > 900.0
    switching = dict(zip(CONTROLLER_OUT, _values(out["controller-switching-differentiator"],
                                                  p["controller-switching-differentiator"]).T))
    assert set(np.unique(switching["alpha"])) == {0.0, 1.0} and len(np.unique(switching["u"])) > 1000
    continuous = dict(zip(CONTROLLER_OUT, _values(out["controller-continuous-linear"],
                                                   p["controller-continuous-linear"]).T))
    assert np.any((continuous["alpha"] > 0) & (continuous["alpha"] < 1)) and len(np.unique(continuous["u"])) > 1000


# ----------------------------------------------------------------------------------------------
# Built without the cross compiler; the FMU Compliance Checker on the DLLs
# ----------------------------------------------------------------------------------------------

class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def test_without_the_cross_compiler_the_build_is_linux64_only_and_says_once_how_to_add_win64(
        win64_fmus, monkeypatch, tmp_path):
    """The same archive minus binaries/win64 (modelDescription.xml, sources/, the .so: the same
    bytes), and one message naming the Debian package, however many FMUs are built."""
    monkeypatch.delenv("CC_WIN64", raising=False)
    monkeypatch.setattr(platforms, "MINGW_CC", "no-such-x86_64-w64-mingw32-gcc")
    monkeypatch.setattr(platforms, "_told", set())
    records = _Records()
    level = build.log.level
    build.log.addHandler(records)
    build.log.setLevel(logging.INFO)
    try:
        linux_only = build_all(tmp_path, force=True)
    finally:
        build.log.removeHandler(records)
        build.log.setLevel(level)
    told = [m for m in records.messages if "win64" in m]
    assert len(told) == 1 and f"apt-get install {platforms.MINGW_PACKAGE}" in told[0], records.messages
    for model_id in MODEL_IDS:
        alone, both = _members(linux_only[model_id]), _members(win64_fmus[model_id])
        assert set(both) - set(alone) == {f"binaries/win64/{model_id}.dll"}
        assert alone["modelDescription.xml"] == both["modelDescription.xml"]
        assert all(alone[n] == both[n] for n in alone), model_id


def test_a_missing_cc_win64_is_one_clear_line(monkeypatch, tmp_path, capsys):
    from fmu_plant.__main__ import main as cli_main

    monkeypatch.setenv("CC_WIN64", "no-such-mingw-gcc")
    assert cli_main(["build", "--out", str(tmp_path), "--force"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "CC_WIN64='no-such-mingw-gcc'" in err and "not found" in err


@pytest.mark.parametrize(("name", "interface"), [
    ("ElectropneumaticBench", "cs"), ("ElectropneumaticBench", "me"), ("LoadForcePID", "cs"),
    ("PaperReference", "cs"), ("SlidingModeController", "cs"),
])
def test_fmu_compliance_checker_on_the_win64_binaries(win64_fmus, wine, tmp_path, name, interface):
    """The FMU Compliance Checker (fmi-library 2.0.3) cross-built for win64, under Wine: it loads
    binaries/win64; 0 warnings and 0 errors found, none logged (as tests/fmu/test_ssp.py on linux64)."""
    checker = os.environ.get("FMU_COMPLIANCE_CHECKER_WIN64") or shutil.which("fmuCheck.win64.exe")
    if not checker:
        pytest.skip("the FMU Compliance Checker for win64 is not installed (fmuCheck.win64.exe on PATH or "
                    "$FMU_COMPLIANCE_CHECKER_WIN64); tools/build-fmu-checker-win64.sh cross-builds it")
    unzipped = tmp_path / "fmu"
    unzipped.mkdir()
    proc = wine([checker, "-k", interface, "-h", "2e-4", "-s", "0.2", "-l", "4", "-o",
                 _windows_path(tmp_path / "out.csv"), "-z", _windows_path(unzipped), _windows_path(win64_fmus[name])],
                timeout=120)
    report = (proc.stdout + proc.stderr).replace("\r\n", "\n")
    assert proc.returncode == 0, report[-2000:]
    assert "Loading 'win64' binary" in report, report[-2000:]  # the DLL, not another binary
    assert "0 warning(s) and error(s)" in report, report[-2000:]
    assert "\t0 Warning(s)\n\t0 Error(s)" in report, report[-2000:]


# ----------------------------------------------------------------------------------------------
# fmpy compile: the sources rebuild anywhere
# ----------------------------------------------------------------------------------------------

def _simulation_inputs(model_id: str) -> tuple[dict, np.ndarray | None]:
    """The start values and input signals (at every macro step) of each FMU's FMPy simulation."""
    times = np.arange(10001) * H
    signal = {"ElectropneumaticBench": _bench_inputs, "LoadForcePID": _pid_inputs,
              "SlidingModeController": _controller_inputs}.get(model_id)
    start = {"ElectropneumaticBench": {"friction_model": 1, "F_c": 100.0, "F_s": 200.0, "tau_valve": 1.5e-3},
             "SlidingModeController": {"y_noise": 1e-5, "seed": 7}}.get(model_id, {})
    if signal is None:
        return start, None
    rows = [signal(t) for t in times]
    names = list(rows[0])
    data = np.array([(t, *(r[n] for n in names)) for t, r in zip(times, rows)],
                    dtype=[("time", float), *((n, float) for n in names)])
    return start, data


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmpy_compile_rebuilds_each_fmu_from_its_sources_alone(fmus, tmp_path, model_id):
    """``fmpy compile`` on the archive without any binary: the rebuilt binary (FMPy's CMake
    Release build, not the project's flags) gives the shipped one's outputs bit for bit."""
    shipped = _members(fmus[model_id])
    source_only = tmp_path / f"{model_id}.fmu"
    with zipfile.ZipFile(source_only, "w", zipfile.ZIP_DEFLATED) as zf:
        for member, data in shipped.items():
            if not member.startswith("binaries/"):
                zf.writestr(member, data)
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(source_only)], capture_output=True,
                          text=True, timeout=600, cwd=tmp_path, check=False)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-2000:]
    rebuilt = _members(source_only)
    so = f"binaries/linux64/{model_id}.so"
    assert so in rebuilt and rebuilt[so] != shipped[so]  # built anew, and differently
    start, signals = _simulation_inputs(model_id)
    outputs = [v.name for v in read_model_description(str(fmus[model_id])).modelVariables if v.causality == "output"]
    results = [simulate_fmu(str(f), stop_time=10000 * H if signals is not None else 20.0, step_size=H,
                            output_interval=H, start_values=start, input=signals, output=outputs)
               for f in (fmus[model_id], source_only)]
    assert len(results[0]) > 10000
    for name in outputs:
        assert np.ptp(results[0][name]) > 0, name  # the outputs move
        assert results[1][name].tobytes() == results[0][name].tobytes(), name
