"""Issue 25's adversarial pass, reproducible: every hostile case built in a folder of its own, the
real command run on it in a subprocess, and the outcome judged by the project's rules.

    PYTHONPATH=. python3 tools/adversarial_pass.py              # every case (about 12 min on 2 cores)
    PYTHONPATH=. python3 tools/adversarial_pass.py -k ssp       # the cases whose surface or name has 'ssp'
    PYTHONPATH=. python3 tools/adversarial_pass.py --list       # the cases, not run

Each case runs ``python -m cosim ...`` (or a ``python -c`` script for the Python API) from a fresh
working folder, with TMPDIR a fresh folder beside it and a timeout; a signal case sends SIGINT or
SIGTERM when the command says it holds (``COSIM_TEST_HOLD=setup|trace|figures``, see
cosim/execution/signals.py) or after a chosen delay. The rules (docs/model.md §5, issue 25):

* always: no Python traceback, no crash signal (rc < 0, 134, 139), no hang past the timeout, nothing
  left in TMPDIR, nothing written outside the --out folder, no secret marker of a file quoted;
* bad input: exactly one line on stderr naming the file, key or variable, exit 2, nothing written;
* a failed run: one line, exit 1, metrics.json ``failed`` with steps equal to the trace's whole rows;
* interrupted: exit 128 + the signal, metrics.json ``interrupted`` (where a run folder was made);
* never ``ok`` for an impossible input.

It prints one line per case (surface, case, verdict, why) and the totals tried / handled / bad by
surface; a case marked ``pending`` (none is, since issue 26's SSP reading landed) would be
counted apart. Exit 1 if any case is bad.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.fmu import faulty  # noqa: E402  (the misbehaving FMU the tests build too)

PY = sys.executable
#: A marker inside the secret files the cases point at: it must never appear in an output.
MARK = "SECRETMARK7f3c"
SECRET = f"root:$y$j9T${MARK}$abc:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\n"
BASE_SCENARIO = "name: q\nextends: paper/switching.yaml\nduration: 0.2\noutput: {plots: false}\n"
SYNTHETIC = ROOT / "scenarios" / "calibration" / "synthetic.csv"
PENDING = "pending issue 26 branch"
#: A marker in the names of files a case tries to write outside its folder (zip-slip, absolute entries).
ESCAPE = "ESCAPE7f3c"


# ------------------------------------------------------------------------------------------
# Cases and what a run gave
# ------------------------------------------------------------------------------------------


@dataclass
class Spec:
    """What to run for a case and what it must give.

    ``expect``: ``bad_input`` (exit 2, one line naming ``names``, nothing written), ``refused``
    (exit 1 or 2, one line naming ``names``, nothing written: an output folder that cannot serve),
    ``failed`` (exit 1, one line, metrics.json failed and consistent), ``interrupted`` (exit
    128 + the signal), ``ok`` (exit 0, metrics ok), ``not_ok`` (refused or failed, never ok),
    ``handled`` (any of those, by the rules)."""

    argv: list[str] = field(default_factory=list)
    expect: str = "bad_input"
    names: tuple[str, ...] = ()
    out: str | None = "out"  # the folder the command may write, relative to the working folder
    signal: tuple[str | float, int] | None = None  # (hold point, or seconds after the start; the signal)
    env: dict[str, str] = field(default_factory=dict)
    timeout: float = 90.0
    code: str | None = None  # a python -c script instead of the cosim command
    shell: str | None = None  # a shell script (run in a mount namespace of its own) instead
    companion: list[str] | None = None  # a cosim command started first, held at setup, SIGINT after
    check: Callable[[Path, Outcome], str | None] | None = None  # a case's own check: why it is bad
    quiet_ok: bool = False  # expect ok: no line at all on stderr
    multi: bool = False  # a file of several problems: one line each, every line naming ``names``
    foreign_out: bool = False  # --out is held by another command of the case: its files are not this one's


@dataclass
class Case:
    surface: str
    name: str
    build: Callable[[Path], Spec]
    pending: bool = False  # issue 26's SSP reading


@dataclass
class Outcome:
    rc: int | None
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool = False


BUILD_NOISE = (" (once: it is cached)", "cosim: test hold at ")


def lines_of(stderr: str) -> list[str]:
    """stderr's lines, without the build's notes and the test hold's."""
    return [ln for ln in stderr.splitlines() if ln.strip() and not any(n in ln for n in BUILD_NOISE)]


def argparse_line(lines: list[str]) -> list[str]:
    """argparse's usage and error as its one error line."""
    if lines and lines[0].startswith("usage:"):
        return [ln for ln in lines if ": error: " in ln]
    return lines


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    found = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in filenames + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            path = os.path.join(dirpath, name)
            try:
                st = os.lstat(path)
            except OSError:
                continue
            found[os.path.relpath(path, folder)] = (st.st_size, st.st_mtime_ns)
    return found


def trace_rows(path: Path) -> tuple[int, str | None]:
    """The data rows of a CSV trace, or why it is not whole."""
    text = path.read_text(errors="replace")
    if not text:
        return 0, None
    if not text.endswith("\n"):
        return 0, f"{path.name} ends in a cut row"
    rows = text.splitlines()
    width = rows[0].count(",")
    for i, row in enumerate(rows[1:], 2):
        if row.count(",") != width:
            return 0, f"{path.name}:{i} is not a whole row"
        try:
            [float(x) for x in row.split(",")]
        except ValueError:
            return 0, f"{path.name}:{i} is not a whole row of numbers"
    return len(rows) - 1, None


def run_folder_problem(folder: Path, status: str | tuple[str, ...]) -> str | None:
    """Why ``folder`` is not a consistent run folder with ``status`` (None: it is)."""
    statuses = (status,) if isinstance(status, str) else status
    left = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    if left:
        return f"{folder.name}: temporary or lock files left: {left}"
    metrics_path = folder / "metrics.json"
    if not metrics_path.is_file():
        return f"{folder.name}: no metrics.json"
    try:
        metrics = json.loads(metrics_path.read_text())
    except ValueError:
        return f"{folder.name}: metrics.json is not JSON"
    if metrics.get("status") not in statuses:
        return f"{folder.name}: metrics.json says {metrics.get('status')!r}, not {'/'.join(statuses)}"
    trace = folder / "trace.csv"
    if trace.is_file():
        rows, why = trace_rows(trace)
        if why:
            return why
        steps = metrics.get("steps")
        if steps not in (rows, rows - 1):
            return f"{folder.name}: metrics.json says {steps} steps, the trace has {rows} whole rows"
    return None


# ------------------------------------------------------------------------------------------
# Running and judging one case
# ------------------------------------------------------------------------------------------


def _reader(stream, sink: list[bytes]) -> None:
    with stream:  # closed at its end
        for chunk in iter(lambda: stream.read1(65536), b""):
            sink.append(chunk)


#: The memory a case's process may take: a case that reads without end (a device for a file) fails
#: with MemoryError instead of taking the machine's memory until the kernel kills something.
MEMORY_LIMIT = 4 * 2**30


def _child_setup() -> None:
    """SIGINT and SIGTERM as an interactive shell leaves them (a pass started with ``&`` or nohup ignores
    SIGINT, and the command would keep ignoring it, by design: cosim.execution.signals.stop_signals);
    the memory bounded (MEMORY_LIMIT)."""
    import resource

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    resource.setrlimit(resource.RLIMIT_DATA, (MEMORY_LIMIT, MEMORY_LIMIT))


def _start(cmd: list[str], cwd: Path, env: dict[str, str]) -> tuple[subprocess.Popen, list[bytes], list[bytes]]:
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=_child_setup,
    )
    out: list[bytes] = []
    err: list[bytes] = []
    proc.readers = [
        threading.Thread(target=_reader, args=(stream, sink), daemon=True)
        for stream, sink in ((proc.stdout, out), (proc.stderr, err))
    ]
    for reader in proc.readers:
        reader.start()
    return proc, out, err


def _drained(proc: subprocess.Popen) -> None:
    """Wait for the readers of an ended process to take what is left in its pipes."""
    for reader in proc.readers:
        reader.join(timeout=5)


def _text(chunks: list[bytes]) -> str:
    return b"".join(chunks).decode("utf-8", errors="replace")


def _wait_for(err: list[bytes], text: str, proc: subprocess.Popen, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in _text(err):
            return True
        if proc.poll() is not None:
            time.sleep(0.1)
            return text in _text(err)
        time.sleep(0.02)
    return False


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def environment(tmp: Path, extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "COSIM_TEST_HOLD"}
    env.update(PYTHONPATH=str(ROOT), TMPDIR=str(tmp), PYTHONDONTWRITEBYTECODE="1", **extra)
    return env


def execute(spec: Spec, work: Path, tmp: Path) -> tuple[Outcome, str | None]:
    """Run the case; the outcome and, for a signal case, why the moment was missed."""
    env = environment(tmp, spec.env)
    if spec.signal and isinstance(spec.signal[0], str):
        env["COSIM_TEST_HOLD"] = spec.signal[0]
    if spec.shell is not None:
        cmd = ["unshare", "-m", "sh", "-c", spec.shell]
    elif spec.code is not None:
        cmd = [PY, "-c", spec.code]
    else:
        cmd = [PY, "-m", "cosim", *spec.argv]
    companion = None
    missed = None
    if spec.companion:
        cenv = {**environment(tmp, {}), "COSIM_TEST_HOLD": "setup"}
        companion, _, cerr = _start([PY, "-m", "cosim", *spec.companion], work, cenv)
        if not _wait_for(cerr, "cosim: test hold at setup", companion, 60):
            missed = "the first command never held at setup"
    t0 = time.monotonic()
    proc, out, err = _start(cmd, work, env)
    if spec.signal and missed is None:
        when, sig = spec.signal
        if isinstance(when, str):
            if not _wait_for(err, f"cosim: test hold at {when}", proc, 60):
                missed = f"the command never held at {when}"
        else:
            time.sleep(when)
        if proc.poll() is None:
            proc.send_signal(sig)
        elif missed is None:
            missed = "the command ended before the signal"
    timed_out = False
    try:
        proc.wait(timeout=max(1.0, spec.timeout - (time.monotonic() - t0)))
    except subprocess.TimeoutExpired:
        timed_out = True
        _kill(proc)
    seconds = time.monotonic() - t0
    if companion is not None:
        if companion.poll() is None:
            companion.send_signal(signal.SIGINT)
        try:
            crc = companion.wait(timeout=60)
            if crc != 128 + signal.SIGINT and missed is None:
                missed = f"the first command, stopped by SIGINT, exited {crc}"
        except subprocess.TimeoutExpired:
            _kill(companion)
            missed = "the first command did not stop on SIGINT"
    for p in (proc, companion):
        if p is not None:
            _drained(p)
    return Outcome(proc.returncode if not timed_out else None, _text(out), _text(err), seconds, timed_out), missed


def judge(spec: Spec, work: Path, tmp: Path, before: dict, outcome: Outcome, missed: str | None) -> str | None:
    """Why the outcome breaks a rule (None: handled)."""
    if outcome.timed_out:
        return f"hung: still running after {spec.timeout:g} s"
    rc = outcome.rc
    if "Traceback (most recent call last)" in outcome.stderr + outcome.stdout:
        tail = [ln for ln in outcome.stderr.splitlines() if ln.strip()][-1:] or ["?"]
        return f"a Python traceback ({tail[0][:120]})"
    if rc < 0 or rc in (134, 139):
        return f"crashed: exit {rc}"
    if MARK in outcome.stderr + outcome.stdout:
        return "quoted the secret file's contents"
    left = [p.name for p in tmp.iterdir()] if tmp.is_dir() else []
    if left:
        return f"left in TMPDIR: {left[:4]}"
    if missed:
        return missed
    out = work / spec.out if spec.out else None
    after = snapshot(work)
    changed = [
        p
        for p, v in after.items()
        if before.get(p) != v
        and not (out is not None and (work / p).resolve().is_relative_to(out.resolve()))
        and not p.startswith("mnt")
    ]
    if changed:
        return f"wrote outside --out: {changed[:3]}"
    lines = argparse_line(lines_of(outcome.stderr))
    expect = spec.expect
    sig = spec.signal[1] if spec.signal else None

    def one_line(names: tuple[str, ...]) -> str | None:
        if spec.multi and lines and all(all(n in ln for n in names) for ln in lines):
            return None
        if len(lines) != 1:
            return f"{len(lines)} lines on stderr: {lines[:3]}"
        missing = [n for n in names if n not in lines[0]]
        if missing:
            return f"the line does not name {missing}: {lines[0][:160]}"
        return None

    def written() -> str | None:
        if spec.companion or spec.foreign_out:  # the folder is the first command's: its check says what it holds
            return None
        if (
            out is not None
            and out.exists()
            and not any(before.get(os.path.relpath(p, work)) for p in [out / "metrics.json"])
        ):
            made = [p.name for p in out.rglob("*")] if out.is_dir() else [out.name]
            if made or not out.is_dir():
                return f"wrote {made[:4]} for an input it refused"
        return None

    def refused(codes: tuple[int, ...]) -> str | None:
        if rc not in codes:
            return f"exit {rc}, not {' or '.join(map(str, codes))}: {lines[:2]}"
        return one_line(spec.names) or written()

    def failed_run() -> str | None:
        if rc != 1:
            return f"exit {rc}, not 1: {lines[:2]}"
        main = [ln for ln in lines if not re.search(r": (warning|Warning|OK|Discard|Pending)\b", ln)]
        if len(main) != 1:
            return f"{len(main)} lines on stderr: {main[:3]}"
        if out is not None and (out / "metrics.json").exists():
            return run_folder_problem(out, "failed")
        return None

    why = None
    if expect == "bad_input":
        why = refused((2,))
    elif expect == "refused":
        why = refused((1, 2))
    elif expect == "failed":
        why = failed_run()
        if why is None and out is not None and not (out / "metrics.json").exists():
            why = "a failed run without metrics.json"
    elif expect == "interrupted":
        if rc != 128 + sig:
            why = f"exit {rc}, not {128 + sig} after {signal.Signals(sig).name}: {lines[:2]}"
        elif len(lines) != 1:
            why = f"{len(lines)} lines on stderr: {lines[:3]}"
        elif out is not None and (out / "metrics.json").exists():
            why = run_folder_problem(out, "interrupted")
    elif expect == "ok":
        if rc != 0:
            why = f"exit {rc}, not 0: {lines[:2]}"
        elif out is not None and (out / "metrics.json").exists():
            why = run_folder_problem(out, "ok")
        elif spec.quiet_ok and lines:
            why = f"lines on stderr: {lines[:2]}"
    elif expect in ("not_ok", "handled"):
        if rc == 0:
            if expect == "not_ok":
                why = f"exit 0 for an impossible input: {outcome.stdout.strip()[:120]}"
            elif out is not None and (out / "metrics.json").exists():
                why = run_folder_problem(out, "ok")
        elif rc == 2:
            why = one_line(spec.names) or written()
        elif rc == 1:
            why = failed_run() if out is not None and (out / "metrics.json").exists() else one_line(())
        elif sig and rc == 128 + sig:
            why = None if len(lines) == 1 else f"{len(lines)} lines on stderr: {lines[:3]}"
        else:
            why = f"exit {rc}: {lines[:2]}"
    else:
        raise ValueError(expect)
    if why is None and spec.check is not None:
        why = spec.check(work, outcome)
    return why


def run_case(case: Case, folder: Path) -> tuple[str, str, float, Outcome | None]:
    work, tmp = folder / "work", folder / "tmp"
    work.mkdir(parents=True)
    tmp.mkdir()
    try:
        spec = case.build(work)
    except Exception as exc:  # the harness's own fault: said, and counted bad
        return "bad", f"the case could not be built: {type(exc).__name__}: {exc}", 0.0, None
    before = snapshot(work)
    outcome, missed = execute(spec, work, tmp)
    why = judge(spec, work, tmp, before, outcome, missed)
    for escaped in list(folder.parent.glob(f"*{ESCAPE}*")) + list(Path("/tmp").glob(f"*{ESCAPE}*")):
        why = why or f"a file escaped its folder: {escaped}"
        escaped.unlink(missing_ok=True)
    detail = why or f"exit {outcome.rc}" + (
        f": {lines_of(outcome.stderr)[0][:140]}" if lines_of(outcome.stderr) else ""
    )
    return ("bad" if why else "handled"), detail, outcome.seconds, outcome


# ------------------------------------------------------------------------------------------
# Shared inputs: made once per pass
# ------------------------------------------------------------------------------------------


class Shared:
    """Inputs many cases share, each made on first use in the pass's folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self._cache: dict[str, Path] = {}

    def _once(self, key: str, make: Callable[[Path], None]) -> Path:
        if key not in self._cache:
            path = self.folder / key
            make(path)
            self._cache[key] = path
        return self._cache[key]

    def base_ssp(self) -> Path:
        def make(path: Path) -> None:
            env = environment(self.folder, {})
            subprocess.run(
                [PY, "-m", "cosim", "export-ssp", "paper/switching", "--set", "duration=0.02", "--out", str(path)],
                check=True,
                capture_output=True,
                env=env,
                cwd=self.folder,
            )

        return self._once("base.ssp", make)

    def trace_rows(self, rows: int = 400) -> list[str]:
        lines = SYNTHETIC.read_text().splitlines()
        return lines[: rows + 1]

    def faulty(self, fault: int, fault_step: int = 25_000) -> Path:
        """An SSP of two faulty_fmu.c FMUs: ``good`` (no fault) feeding ``faulty`` (``fault``)."""

        def make(path: Path) -> None:
            from cosim.execution import ssp  # the archive's text as the project writes it

            good = self.fmu(0, fault_step)
            bad = self.fmu(fault, fault_step)
            comps = [ssp.Component("good", good), ssp.Component("faulty", bad)]
            text = ssp.ssd_text(f"faulty-{fault}", comps, [("good", "y", "faulty", "x")], 30.0, 1e-3, "gauss-seidel")
            with zipfile.ZipFile(path, "w") as zf:
                zf.writestr(
                    "SystemStructure.ssd",
                    text.replace(f"resources/{bad.name}", "resources/faulty.fmu").replace(
                        f"resources/{good.name}", "resources/good.fmu"
                    ),
                )
                zf.write(good, "resources/good.fmu")
                zf.write(bad, "resources/faulty.fmu")

        return self._once(f"faulty-{fault}-{fault_step}.ssp", make)

    def fmu(
        self,
        fault: int,
        fault_step: int = 25_000,
        description: str | None = None,
        platform: str = "linux64",
        name: str | None = None,
    ) -> Path:
        def make(path: Path) -> None:
            faulty.build(path, fault, fault_step, description, platform or None)

        return self._once(name or f"faulty-{fault}-{fault_step}.fmu", make)

    def inner_bomb(self) -> Path:
        def make(path: Path) -> None:
            with (
                zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf,
                zf.open("binaries/zeros.bin", "w", force_zip64=True) as f,
            ):
                block = bytes(1 << 24)
                for _ in range(70):  # 1.17 GB of zeros, about 1 MB compressed
                    f.write(block)

        return self._once("bomb.fmu", make)


faulty_description = faulty.description


SHARED: Shared | None = None


def shared() -> Shared:
    assert SHARED is not None
    return SHARED


# ------------------------------------------------------------------------------------------
# Helpers to write the cases' files
# ------------------------------------------------------------------------------------------


def write(work: Path, name: str, text: str | bytes) -> Path:
    path = work / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def secret(work: Path, name: str = "shadow") -> Path:
    return write(work, name, SECRET)


def scenario(work: Path, body: str | bytes, name: str = "s.yaml") -> Path:
    return write(work, name, body)


def bad_yaml(
    body: str | bytes, *names: str, argv: tuple[str, ...] = (), expect: str = "bad_input", file: str = "s.yaml"
) -> Callable[[Path], Spec]:
    def build(work: Path) -> Spec:
        scenario(work, body, file)
        return Spec(["run", file, "--out", "out", *argv], expect=expect, names=names or (file,))

    return build


def multi(spec: Spec) -> Spec:
    spec.multi = True
    return spec


def bad_set(
    *sets: str, names: tuple[str, ...] = ("--set",), extra: tuple[str, ...] = (), expect: str = "bad_input"
) -> Callable[[Path], Spec]:
    def build(work: Path) -> Spec:
        scenario(work, BASE_SCENARIO)
        argv = ["run", "s.yaml", "--out", "out", *extra]
        for s in sets:
            argv += ["--set", s]
        return Spec(argv, expect=expect, names=names)

    return build


def ssp_edit(
    src: Path,
    dst: Path,
    ssd: Callable[[str], str] | None = None,
    extra: dict[str, bytes] | None = None,
    drop: tuple[str, ...] = (),
    replace: dict[str, bytes] | None = None,
    infos: list[tuple[zipfile.ZipInfo, bytes]] | None = None,
) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if replace and info.filename in replace:
                data = replace[info.filename]
            elif info.filename == "SystemStructure.ssd" and ssd is not None:
                data = ssd(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
        for info, data in infos or []:
            zout.writestr(info, data)
    return dst


def sub(pattern: str, repl: str, count: int = 1) -> Callable[[str], str]:
    return lambda t: re.sub(pattern, repl, t, count=count)


def attr(name: str, value: str) -> Callable[[str], str]:
    return sub(rf'\b{name}="[^"]*"', f'{name}="{value}"')


def ssp_case(
    ssd: Callable[[str], str] | None = None,
    expect: str = "bad_input",
    names: tuple[str, ...] = ("case.ssp",),
    argv: tuple[str, ...] = (),
    **edit,
) -> Callable[[Path], Spec]:
    def build(work: Path) -> Spec:
        kw = {k: (v(work) if callable(v) else v) for k, v in edit.items()}
        ssp_edit(shared().base_ssp(), work / "case.ssp", ssd, **kw)
        return Spec(["run", "case.ssp", "--out", "out", *argv], expect=expect, names=names)

    return build


def inner_fmu(
    member: str = "resources/PaperReference.fmu",
    edit: Callable[[zipfile.ZipFile, zipfile.ZipFile], None] | None = None,
    replace_md: str | None = None,
    drop: tuple[str, ...] = (),
    extra: dict[str, bytes] | None = None,
    infos: list[tuple[zipfile.ZipInfo, bytes]] | None = None,
):
    """A ``replace=`` for ssp_case: the archive's ``member`` FMU rewritten."""

    def make(work: Path) -> dict[str, bytes]:
        import io

        with zipfile.ZipFile(shared().base_ssp()) as z:
            original = z.read(member)
        buf = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(original)) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                if info.filename in drop:
                    continue
                data = zin.read(info)
                if info.filename == "modelDescription.xml" and replace_md is not None:
                    data = replace_md.encode() if not callable(replace_md) else replace_md(data.decode()).encode()
                zout.writestr(info, data)
            for name, data in (extra or {}).items():
                zout.writestr(name, data)
            for info, data in infos or []:
                zout.writestr(info, data)
        return {member: buf.getvalue()}

    return make


def symlink_info(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target.encode()


def foreign_two(first: Path, second: Path, connections: list[tuple[str, str, str, str]], extra_ssd=None):
    """An SSP of the faulty FMUs ``first`` (as ``a``) and ``second`` (as ``b``)."""

    def make(path: Path) -> None:
        from cosim.execution import ssp

        comps = [ssp.Component("a", first), ssp.Component("b", second)]
        text = ssp.ssd_text("two", comps, connections, 0.05, 1e-3, "gauss-seidel")
        text = text.replace(f"resources/{first.name}", "resources/a.fmu").replace(
            f"resources/{second.name}", "resources/b.fmu"
        )
        if extra_ssd:
            text = extra_ssd(text)
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("SystemStructure.ssd", text)
            zf.write(first, "resources/a.fmu")
            zf.write(second, "resources/b.fmu")

    return make


def api(code: str, expect_raise: bool = True) -> Callable[[Path], Spec]:
    """A script of the Python API: it must raise cosim.ScenarioError with one-line messages, never run."""
    script = f"""
import sys, cosim
try:
    result = {code}
except cosim.ScenarioError as exc:
    for line in str(exc).strip().splitlines() or [""]:  # one line a problem, as the command prints them
        print("cosim-api: " + line, file=sys.stderr)
    sys.exit(2)
except Exception as exc:
    first = (str(exc).splitlines() or [""])[0][:200]
    print("cosim-api: not a ScenarioError: " + type(exc).__name__ + ": " + first, file=sys.stderr)
    sys.exit(4)
print("RAN", getattr(result, "status", result))
sys.exit(0)
"""

    def build(work: Path) -> Spec:
        return Spec(code=script, expect="bad_input" if expect_raise else "ok", out="out", names=("cosim-api:",))

    return build


# ------------------------------------------------------------------------------------------
# The cases, by surface
# ------------------------------------------------------------------------------------------

ALIAS_BOMB = (
    "a: &a [x,x,x,x,x,x,x,x,x]\n"
    + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},"
        f"*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)}]\n"
        for i in range(8)
    )
    + "name: bomb\n"
)


def scenario_cases() -> list[Case]:
    S = "scenario"
    B = BASE_SCENARIO
    c = [
        Case(S, "alias bomb (billion laughs)", bad_yaml(ALIAS_BOMB)),
        Case(
            S,
            "alias bomb in a key's value",
            bad_yaml(
                B
                + "description: "
                + "&x "
                + "["
                + ",".join(["y"] * 50)
                + "]\n"
                + "".join(
                    f"d{i}: &x{i} [*x,*x,*x,*x,*x,*x,*x,*x]\n".replace("*x", f"*x{i - 1}" if i else "*x")
                    for i in range(7)
                )
            ),
        ),
        Case(S, "duration 1e400 (inf)", bad_yaml(B + "duration: 1e400\n", "duration")),
        Case(S, "duration .nan", bad_yaml(B.replace("duration: 0.2", "duration: .nan"), "duration")),
        Case(S, "duration -1", bad_yaml(B.replace("duration: 0.2", "duration: -1"), "duration")),
        Case(S, "duration a string", bad_yaml(B.replace("duration: 0.2", "duration: abc"), "duration")),
        Case(S, "duration a list", bad_yaml(B.replace("duration: 0.2", "duration: [1, 2]"), "duration")),
        Case(S, "step 0", bad_yaml(B + "step: 0\n", "step")),
        Case(S, "step 1e-300 (steps no run finishes)", bad_yaml(B + "step: 1.0e-300\n", "step")),
        Case(S, "duration 1e300", bad_yaml(B.replace("duration: 0.2", "duration: 1.0e+300"), "duration")),
        Case(S, "controller.k1 .nan", bad_yaml(B + "controller: {k1: .nan}\n", "k1")),
        Case(S, "controller.k1 1e308", bad_yaml(B + "controller: {k1: 1.0e+308}\n", "k1", expect="handled")),
        Case(S, "controller a list", bad_yaml(B + "controller: [1, 2]\n", "controller")),
        Case(S, "controller.type unknown", bad_yaml(B + "controller: {type: bogus}\n", "type")),
        Case(S, "unknown top key", bad_yaml(B + "durtion: 3\n", "durtion")),
        Case(S, "unknown nested key", bad_yaml(B + "controller: {kk: 3}\n", "kk")),
        Case(S, "bench.F_c negative", bad_yaml(B + "bench: {F_c: -5.0}\n", "F_c")),
        Case(S, "sensing.mode unknown", bad_yaml(B + "sensing: {mode: psychic}\n", "mode")),
        Case(S, "seed 2**70", bad_yaml(B + f"seed: {2**70}\n", "seed")),
        Case(S, "reference.kind unknown", bad_yaml(B + "reference: {kind: zigzag}\n", "kind")),
        Case(S, "load.amplitude .inf", bad_yaml(B + "load: {amplitude: .inf}\n", "amplitude")),
        Case(S, "output a string", bad_yaml(B.replace("output: {plots: false}", "output: yes please"), "output")),
        Case(S, "master.order unknown", bad_yaml(B + "master: {order: random}\n", "order")),
        Case(
            S,
            "extends cycle of two",
            lambda w: (
                scenario(w, "name: b\nextends: s.yaml\n", "b.yaml"),
                bad_yaml("name: a\nextends: b.yaml\n", "extends")(w),
            )[1],
        ),
        Case(S, "extends itself", bad_yaml("name: a\nextends: s.yaml\nduration: 0.2\n", "extends")),
        Case(S, "extends a missing file", bad_yaml("name: a\nextends: nowhere.yaml\n", "nowhere.yaml")),
        Case(
            S,
            "extends a directory",
            lambda w: ((w / "adir").mkdir(), bad_yaml("name: a\nextends: adir\n", "adir")(w))[1],
        ),
        Case(S, "extends /dev/zero", bad_yaml("name: a\nextends: /dev/zero\n", "/dev/zero")),
        Case(S, "extends a number", bad_yaml("name: a\nextends: 5\n", "extends")),
        Case(
            S,
            "run a directory",
            lambda w: ((w / "d.yaml").mkdir(), Spec(["run", "d.yaml", "--out", "out"], names=("d.yaml",)))[1],
        ),
        Case(S, "run a missing file", lambda w: Spec(["run", "missing.yaml", "--out", "out"], names=("missing",))),
        Case(S, "run /dev/zero", lambda w: Spec(["run", "/dev/zero", "--out", "out"], names=("/dev/zero",))),
        Case(
            S,
            "run a FIFO",
            lambda w: (
                os.mkfifo(w / "f.yaml"),
                Spec(["run", "f.yaml", "--out", "out"], expect="handled", names=("f.yaml",), timeout=30),
            )[1],
        ),
        Case(S, "a UTF-8 byte-order mark", bad_yaml(b"\xef\xbb\xbf" + B.encode(), expect="ok")),
        Case(S, "not UTF-8 (Latin-1 description)", bad_yaml(B.encode() + b"description: caf\xe9\n")),
        Case(S, "NUL bytes", bad_yaml(B.encode() + b"description: a\x00b\n")),
        Case(S, "a 12 MB file", bad_yaml(B + "#" + "x" * 12_000_000 + "\n")),
        Case(S, "a list at the top", bad_yaml("- 1\n- 2\n")),
        Case(S, "an empty file", bad_yaml("")),
        Case(S, "a duplicate key", bad_yaml(B + "duration: 0.3\n", "duration")),
        Case(S, "nesting 5000 deep", bad_yaml(B + "description: " + "[" * 5000 + "]" * 5000 + "\n")),
        Case(S, "a python/object tag", bad_yaml(B + "description: !!python/object/apply:os.system ['touch pwned']\n")),
        Case(S, "a non-string key", bad_yaml(B + "1: 2\n")),
        Case(S, "a 100k-character key", bad_yaml(B + "k" * 100_000 + ": 1\n")),
        Case(
            S,
            "name ../../escape without --out",
            lambda w: (
                scenario(w, B.replace("name: q", "name: ../../escape")),
                Spec(["run", "s.yaml"], expect="handled", names=("name",), out="results"),
            )[1],
        ),
        Case(
            S,
            "name /tmp/abs without --out",
            lambda w: (
                scenario(w, B.replace("name: q", f"name: /tmp/abs{ESCAPE}")),
                Spec(["run", "s.yaml"], expect="handled", names=("name",), out="results"),
            )[1],
        ),
        Case(
            S,
            "output.format unknown",
            bad_yaml(B.replace("output: {plots: false}", "output: {plots: false, format: xls}"), "format"),
        ),
        Case(S, "run a secret file", lambda w: Spec(["run", str(secret(w))], names=("shadow",), multi=True)),
        Case(
            S,
            "extends a secret file",
            lambda w: (secret(w), multi(bad_yaml("name: a\nextends: shadow\n", "shadow")(w)))[1],
        ),
        # --set and --duration
        Case(S, "--set k1=abc", bad_set("controller.k1=abc", names=("controller.k1",))),
        Case(S, "--set unknown key", bad_set("controller.nope=1", names=("nope",))),
        Case(S, "--set without =", bad_set("controller.k1", names=("controller.k1",))),
        Case(S, "--set duration=nan", bad_set("duration=nan", names=("duration",))),
        Case(S, "--set controller=5", bad_set("controller=5", names=("controller",))),
        Case(S, "--set F_c=[1,2]", bad_set("bench.F_c=[1,2]", names=("F_c",))),
        Case(S, "--set controller..k1=1", bad_set("controller..k1=1")),
        Case(S, "--set alias bomb value", bad_set("description=" + ALIAS_BOMB.replace("\n", ", ").rstrip(", "))),
        Case(S, "--set step=0", bad_set("step=0", names=("step",))),
        Case(S, "--set seed=1e30", bad_set("seed=1e30", names=("seed",))),
        Case(S, "--duration 0", bad_set(names=("--duration",), extra=("--duration", "0"))),
        Case(S, "--duration nan", bad_set(names=("--duration",), extra=("--duration", "nan"))),
        Case(S, "--duration -inf", bad_set(names=("--duration",), extra=("--duration", "-inf"))),
        Case(S, "--duration 1e300", bad_set(names=("duration",), extra=("--duration", "1e300"))),
        Case(S, "--step on a scenario", bad_set(names=("--step",), extra=("--step", "0.001"))),
        Case(
            S,
            "y_ref 1e308 (reference amplitude)",
            bad_yaml(B + "reference: {kind: sine, amplitude: 1.0e+308}\n", "amplitude", expect="not_ok"),
        ),
        Case(S, "u_max 1e308", bad_yaml(B + "controller: {u_max: 1.0e+308}\n", "u_max", expect="handled")),
        Case(S, "a sound run (control)", bad_yaml(B, expect="ok")),
    ]
    return c


def out_cases() -> list[Case]:
    O = "output folder"

    def with_base(spec_fn):
        def build(work: Path) -> Spec:
            scenario(work, BASE_SCENARIO)
            return spec_fn(work)

        return build

    def ro(cmd: str) -> Callable[[Path], Spec]:
        def build(work: Path) -> Spec:
            scenario(work, BASE_SCENARIO)
            (work / "mnt").mkdir()
            script = f"mount -t tmpfs -o ro,size=1m tmpfs {work}/mnt && cd {work} && {PY} -m cosim {cmd} --out mnt/out"
            return Spec(shell=script, expect="refused", names=("mnt/out",), out="mnt")

        return build

    return [
        Case(
            O,
            "--out a file (run)",
            with_base(
                lambda w: (write(w, "f", "x"), Spec(["run", "s.yaml", "--out", "f"], "refused", ("f",), out=None))[1]
            ),
        ),
        Case(
            O,
            "--out under a file (run)",
            with_base(
                lambda w: (write(w, "f", "x"), Spec(["run", "s.yaml", "--out", "f/sub"], "refused", ("f",), out=None))[
                    1
                ]
            ),
        ),
        Case(
            O,
            "--out /dev/null (run)",
            with_base(lambda w: Spec(["run", "s.yaml", "--out", "/dev/null"], "refused", ("/dev/null",), out=None)),
        ),
        Case(
            O,
            "--out empty string (run)",
            with_base(lambda w: Spec(["run", "s.yaml", "--out", ""], "handled", (), out=None)),
        ),
        Case(O, "--out read-only (run)", ro("run s.yaml")),
        Case(
            O,
            "--out read-only (run FILE.ssp)",
            lambda w: (shutil.copy(shared().base_ssp(), w / "b.ssp"), ro("run b.ssp")(w))[1],
        ),
        Case(
            O,
            "two runs at once into one --out",
            with_base(
                lambda w: Spec(
                    ["run", "s.yaml", "--out", "out"],
                    "refused",
                    ("out",),
                    companion=["run", "s.yaml", "--out", "out"],
                    check=lambda wk, o: run_folder_problem(wk / "out", "interrupted"),
                )
            ),
        ),
        Case(
            O,
            "an SSP run into a folder a scenario run holds",
            with_base(
                lambda w: (
                    shutil.copy(shared().base_ssp(), w / "b.ssp"),
                    Spec(
                        ["run", "b.ssp", "--out", "out"],
                        "refused",
                        ("out",),
                        companion=["run", "s.yaml", "--out", "out"],
                        check=lambda wk, o: run_folder_problem(wk / "out", "interrupted"),
                    ),
                )[1]
            ),
        ),
        Case(
            O,
            "two SSP runs at once into one --out",
            lambda w: (
                shutil.copy(shared().base_ssp(), w / "b.ssp"),
                Spec(["run", "b.ssp", "--out", "out"], "refused", ("out",), companion=["run", "b.ssp", "--out", "out"]),
            )[1],
        ),
        Case(
            O,
            "--out a file (run FILE.ssp)",
            lambda w: (
                shutil.copy(shared().base_ssp(), w / "b.ssp"),
                write(w, "f", "x"),
                Spec(["run", "b.ssp", "--out", "f"], "refused", ("f",), out=None),
            )[2],
        ),
        Case(
            O,
            "a stale lock and .part of a killed run",
            with_base(
                lambda w: (
                    write(w, "out/.trace.csv.12345.part", "time,y\n0,"),
                    write(w, "out/.cosim.lock", "99999"),
                    Spec(["run", "s.yaml", "--out", "out"], "ok"),
                )[2]
            ),
        ),
        Case(
            O,
            "rerun into a finished run's folder",
            with_base(
                lambda w: (
                    subprocess.run(
                        [PY, "-m", "cosim", "run", "s.yaml", "--out", "out"],
                        cwd=w,
                        capture_output=True,
                        env=environment(w, {}),
                    ),
                    Spec(["run", "s.yaml", "--out", "out"], "ok"),
                )[1]
            ),
        ),
        Case(
            O,
            "--out a file (export-ssp target a dir)",
            with_base(
                lambda w: (
                    (w / "x.ssp").mkdir(),
                    Spec(["export-ssp", "s.yaml", "--out", "x.ssp"], "refused", ("x.ssp",), out=None),
                )[1]
            ),
        ),
    ]


def ssp_cases() -> list[Case]:
    P = "ssp"

    def big_ssd(t):
        return t.replace(
            "</ssd:SystemStructureDescription>", "<!--" + "x" * 30_000_000 + "-->\n</ssd:SystemStructureDescription>"
        )

    def xxe(w):
        return {
            "SystemStructure.ssd": (
                f'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY s SYSTEM "file://{secret(w)}">]>\n'
                + shared_ssd().split("?>", 1)[1].replace('name="paper-switching"', 'name="&s;"', 1)
            ).encode()
        }

    laughs = (
        '<?xml version="1.0"?>\n<!DOCTYPE l [<!ENTITY a "aaaaaaaaaa">'
        + "".join(f'<!ENTITY {chr(98 + i)} "' + f"&{chr(97 + i)};" * 10 + '">' for i in range(9))
        + "]>\n"
    )
    c = [
        # the experiment's times and steps
        Case(P, "stopTime abc", ssp_case(attr("stopTime", "abc"), names=("case.ssp", "stopTime"))),
        Case(P, "startTime x", ssp_case(attr("startTime", "x"), names=("case.ssp", "startTime"))),
        Case(P, "stopTime -1", ssp_case(attr("stopTime", "-1"), names=("case.ssp", "stopTime"))),
        Case(P, "stopTime 1e9", ssp_case(attr("stopTime", "1e9"), names=("case.ssp",))),
        Case(P, "stopTime nan", ssp_case(attr("stopTime", "nan"), names=("case.ssp", "stopTime"))),
        Case(P, "stopTime inf", ssp_case(attr("stopTime", "inf"), names=("case.ssp", "stopTime"))),
        Case(P, "stopTime 1e308", ssp_case(attr("stopTime", "1e308"), names=("case.ssp",))),
        Case(P, "stopTime empty", ssp_case(attr("stopTime", ""), names=("case.ssp", "stopTime"))),
        Case(P, "stopTime equal to startTime", ssp_case(attr("stopTime", "0.0"), names=("case.ssp", "stopTime"))),
        Case(P, "startTime -inf", ssp_case(attr("startTime", "-inf"), names=("case.ssp", "startTime"))),
        Case(
            P,
            "startTime 45 stopTime 45.02 (runs 45..45.02)",
            ssp_case(
                lambda t: attr("stopTime", "45.02")(attr("startTime", "45")(t)),
                expect="ok",
            ),
        ),
        Case(P, "step 0", ssp_case(attr("step", "0"), names=("case.ssp", "step"))),
        Case(P, "step 1e-300", ssp_case(attr("step", "1e-300"), names=("case.ssp",))),
        Case(P, "step -1", ssp_case(attr("step", "-1"), names=("case.ssp", "step"))),
        Case(P, "step nan", ssp_case(attr("step", "nan"), names=("case.ssp", "step"))),
        Case(P, "step abc", ssp_case(attr("step", "abc"), names=("case.ssp", "step"))),
        Case(P, "step longer than the run", ssp_case(attr("step", "1.0"), expect="handled")),
        Case(P, "order foo", ssp_case(attr("order", "foo"), names=("case.ssp", "order"))),
        Case(
            P,
            "no DefaultExperiment",
            ssp_case(
                (lambda t: re.sub(r"<ssd:DefaultExperiment.*?</ssd:DefaultExperiment>", "", t, flags=re.S)),
                expect="handled",
            ),
        ),
        Case(
            P,
            "no master annotation",
            ssp_case(lambda t: re.sub(r"<ssd:Annotations>.*?</ssd:Annotations>", "", t, flags=re.S), expect="handled"),
        ),
        # the command line
        Case(P, "--duration 0", ssp_case(names=("--duration",), argv=("--duration", "0"))),
        Case(P, "--duration nan", ssp_case(names=("--duration",), argv=("--duration", "nan"))),
        Case(P, "--duration 1e300", ssp_case(names=("case.ssp",), argv=("--duration", "1e300"))),
        Case(P, "--step 0", ssp_case(names=("--step",), argv=("--step", "0"))),
        Case(P, "--step 1e-300", ssp_case(names=("case.ssp",), argv=("--step", "1e-300"))),
        Case(P, "--order foo", ssp_case(names=("--order",), argv=("--order", "foo"))),
        Case(P, "--set on an archive", ssp_case(names=("--set",), argv=("--set", "duration=1"))),
        # the archive itself
        Case(
            P,
            "not a zip",
            lambda w: (
                write(w, "case.ssp", "just text\n"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "an empty file",
            lambda w: (write(w, "case.ssp", b""), Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)))[1],
        ),
        Case(
            P,
            "a truncated zip",
            lambda w: (
                write(w, "case.ssp", shared().base_ssp().read_bytes()[:300_000]),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a corrupted entry (bad CRC)",
            lambda w: (
                write(w, "case.ssp", corrupt_entry(shared().base_ssp())),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a directory named .ssp",
            lambda w: ((w / "case.ssp").mkdir(), Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)))[1],
        ),
        Case(P, "a missing .ssp", lambda w: Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",))),
        Case(
            P,
            "a symlinked .ssp",
            lambda w: (
                os.symlink(shared().base_ssp(), w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], expect="handled", names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a symlink to /dev/zero named .ssp",
            lambda w: (
                os.symlink("/dev/zero", w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a symlink to /dev/urandom named .ssp",
            lambda w: (
                os.symlink("/dev/urandom", w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a secret text named .ssp",
            lambda w: (write(w, "case.ssp", SECRET), Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)))[1],
        ),
        Case(P, "zip-slip entry", ssp_case(extra={f"../../../{ESCAPE}slip": b"x"}, expect="handled")),
        Case(P, "absolute entry", ssp_case(extra={f"/tmp/{ESCAPE}abs": b"x"}, expect="handled")),
        Case(
            P,
            "a symlink entry to /etc/passwd",
            ssp_case(infos=[symlink_info("resources/link", "/etc/passwd")], expect="handled"),
        ),
        Case(
            P,
            "a symlink entry as the ssd",
            ssp_case(
                drop=("SystemStructure.ssd",),
                infos=[symlink_info("SystemStructure.ssd", "/etc/passwd")],
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "a symlink entry as an FMU",
            ssp_case(
                drop=("resources/PaperReference.fmu",),
                infos=[symlink_info("resources/PaperReference.fmu", "/etc/passwd")],
                names=("case.ssp",),
            ),
        ),
        Case(P, "missing SystemStructure.ssd", ssp_case(drop=("SystemStructure.ssd",), names=("case.ssp",))),
        Case(P, "ssd not XML", ssp_case(lambda t: "not < xml", names=("case.ssp",))),
        Case(P, "ssd empty", ssp_case(lambda t: "", names=("case.ssp",))),
        Case(P, "ssd not UTF-8", ssp_case(replace={"SystemStructure.ssd": b"\xff\xfe\x00<\x81"}, names=("case.ssp",))),
        Case(
            P,
            "ssd with a BOM",
            lambda w: (
                ssp_edit(
                    shared().base_ssp(),
                    w / "case.ssp",
                    replace={"SystemStructure.ssd": b"\xef\xbb\xbf" + shared_ssd().encode()},
                ),
                Spec(["run", "case.ssp", "--out", "out"], expect="handled", names=("case.ssp",)),
            )[1],
        ),
        Case(P, "ssd of 30 MB", ssp_case(big_ssd, expect="handled")),
        Case(P, "XXE: an external entity naming a secret", ssp_case(replace=xxe, names=("case.ssp",), expect="not_ok")),
        Case(
            P,
            "billion laughs in the ssd",
            ssp_case(
                lambda t: laughs + t.split("?>", 1)[1].replace('name="paper-switching"', 'name="&j;"', 1),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an outer bomb over 1 GB",
            lambda w: (
                outer_bomb(shared().base_ssp(), w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "a bomb inside an inner FMU",
            ssp_case(extra=lambda w: {"resources/bomb.fmu": shared().inner_bomb().read_bytes()}, names=("case.ssp",)),
        ),
        Case(
            P,
            "the reference FMU a bomb",
            ssp_case(
                replace=lambda w: {"resources/PaperReference.fmu": shared().inner_bomb().read_bytes()},
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "100k entries",
            lambda w: (
                many_entries(shared().base_ssp(), w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",), expect="handled"),
            )[1],
        ),
        Case(
            P,
            "two SystemStructure.ssd entries",
            ssp_case(infos=[(zipfile.ZipInfo("SystemStructure.ssd"), b"<x/>")], expect="handled"),
        ),
        # components
        Case(
            P,
            "two components of one name",
            ssp_case(lambda t: t.replace('name="bench"', 'name="controller"', 1), names=("case.ssp", "controller")),
        ),
        Case(
            P,
            "a component's source missing",
            ssp_case(drop=("resources/PaperReference.fmu",), names=("case.ssp", "PaperReference")),
        ),
        Case(
            P,
            "a source ../outside.fmu",
            ssp_case(lambda t: t.replace("resources/PaperReference.fmu", "../outside.fmu"), names=("case.ssp",)),
        ),
        Case(
            P,
            "a source /etc/passwd",
            ssp_case(lambda t: t.replace("resources/PaperReference.fmu", "/etc/passwd"), names=("case.ssp",)),
        ),
        Case(
            P,
            "a source file:// URI to a secret",
            lambda w: ssp_case(
                lambda t: t.replace("resources/PaperReference.fmu", f"file://{secret(w)}"), names=("case.ssp",)
            )(w),
        ),
        Case(
            P,
            "a source http:// URL",
            ssp_case(
                lambda t: t.replace("resources/PaperReference.fmu", "http://127.0.0.1:9/x.fmu"), names=("case.ssp",)
            ),
        ),
        Case(
            P,
            "a source that is a directory entry",
            ssp_case(lambda t: t.replace("resources/PaperReference.fmu", "resources/"), names=("case.ssp",)),
        ),
        Case(
            P,
            "a source that is not a zip",
            ssp_case(replace={"resources/PaperReference.fmu": b"not a zip"}, names=("case.ssp",)),
        ),
        Case(
            P,
            "a source that is a secret text",
            ssp_case(replace={"resources/PaperReference.fmu": SECRET.encode()}, names=("case.ssp",)),
        ),
        Case(
            P,
            "an inner FMU with a zip-slip entry",
            ssp_case(replace=inner_fmu(extra={f"../../../{ESCAPE}in": b"x"}), names=("case.ssp", "PaperReference.fmu")),
        ),
        Case(
            P,
            "an inner FMU with an absolute entry",
            ssp_case(replace=inner_fmu(extra={f"/tmp/{ESCAPE}inabs": b"x"}), names=("case.ssp", "PaperReference.fmu")),
        ),
        Case(
            P,
            "an inner FMU with a symlink entry",
            ssp_case(replace=inner_fmu(infos=[symlink_info("resources/link", "/etc/passwd")]), expect="handled"),
        ),
        Case(
            P,
            "an inner FMU's binary a symlink",
            ssp_case(
                replace=inner_fmu(
                    drop=("binaries/linux64/PaperReference.so",),
                    infos=[symlink_info("binaries/linux64/PaperReference.so", "/bin/ls")],
                ),
                names=("case.ssp",),
                expect="not_ok",
            ),
        ),
        Case(
            P,
            "a component type unknown",
            ssp_case(
                lambda t: t.replace('type="application/x-fmu-sharedlibrary"', 'type="application/x-ssp-package"', 1),
                names=("case.ssp",),
                expect="handled",
            ),
        ),
        Case(
            P,
            "a component name with a slash",
            ssp_case(lambda t: t.replace('"reference"', '"../ref"'), expect="handled"),
        ),
        Case(
            P,
            "a component name empty",
            ssp_case(lambda t: t.replace('"reference"', '""'), names=("case.ssp",), expect="handled"),
        ),
        Case(
            P,
            "no components",
            ssp_case(
                lambda t: re.sub(r"<ssd:Elements>.*?</ssd:Elements>", "<ssd:Elements/>", t, flags=re.S),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "no System",
            ssp_case(lambda t: re.sub(r"<ssd:System .*?</ssd:System>", "", t, flags=re.S), names=("case.ssp",)),
        ),
        Case(
            P,
            "the wrong namespace",
            ssp_case(
                lambda t: t.replace("http://ssp-standard.org/SSP1/SystemStructureDescription", "urn:other"),
                names=("case.ssp",),
            ),
        ),
        # connections
        Case(
            P,
            "a connection to an unknown element",
            ssp_case(
                lambda t: t.replace('endElement="bench" endConnector="u"', 'endElement="nobody" endConnector="u"'),
                names=("case.ssp", "nobody"),
            ),
        ),
        Case(
            P,
            "a connection to an unknown connector",
            ssp_case(
                lambda t: t.replace('endConnector="u"/>', 'endConnector="nothing"/>'), names=("case.ssp", "nothing")
            ),
        ),
        Case(
            P,
            "a connection ending at an output",
            ssp_case(
                lambda t: t.replace(
                    '<ssd:Connection startElement="controller" startConnector="u" endElement="bench" '
                    'endConnector="u"/>',
                    '<ssd:Connection startElement="controller" startConnector="u" endElement="bench" '
                    'endConnector="y"/>',
                ),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an input connected twice",
            ssp_case(
                lambda t: t.replace(
                    "</ssd:Connections>",
                    '<ssd:Connection startElement="bench" startConnector="v" endElement="controller" '
                    'endConnector="y"/></ssd:Connections>',
                ),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "a connection without endConnector",
            ssp_case(lambda t: t.replace(' endConnector="u"/>', "/>"), names=("case.ssp",)),
        ),
        # parameter bindings
        Case(
            P,
            "a binding of an unknown parameter",
            ssp_case(
                lambda t: t.replace('<ssv:Parameter name="k1">', '<ssv:Parameter name="k_nope">'),
                names=("case.ssp", "k_nope"),
            ),
        ),
        Case(
            P,
            "a Real binding abc",
            ssp_case(sub(r'(<ssv:Parameter name="k1"><ssv:Real value=")[^"]*', r"\1abc"), names=("case.ssp", "k1")),
        ),
        Case(
            P,
            "a Real binding NaN",
            ssp_case(sub(r'(<ssv:Parameter name="k1"><ssv:Real value=")[^"]*', r"\1NaN"), names=("case.ssp", "k1")),
        ),
        Case(
            P,
            "a Real binding 1e999",
            ssp_case(
                sub(r'(<ssv:Parameter name="k1"><ssv:Real value=")[^"]*', r"\g<1>1e999"), names=("case.ssp", "k1")
            ),
        ),
        Case(
            P,
            "a Real binding without value",
            ssp_case(sub(r'(<ssv:Parameter name="k1"><ssv:Real) value="[^"]*"', r"\1"), names=("case.ssp", "k1")),
        ),
        Case(
            P,
            "an Integer binding 1.5",
            ssp_case(
                sub(r'(<ssv:Parameter name="type"><ssv:Integer value=")[^"]*', r"\g<1>1.5"), names=("case.ssp", "type")
            ),
        ),
        Case(
            P,
            "an Integer binding 1e30",
            ssp_case(
                sub(r'(<ssv:Parameter name="type"><ssv:Integer value=")[^"]*', r"\g<1>1000000000000000000000000000000"),
                names=("case.ssp", "type"),
            ),
        ),
        Case(
            P,
            "a Real binding 2.5 for an Integer",
            ssp_case(
                sub(
                    r'<ssv:Parameter name="type"><ssv:Integer value="[^"]*"',
                    '<ssv:Parameter name="type"><ssv:Real value="2.5"',
                ),
                names=("case.ssp", "type"),
            ),
        ),
        Case(
            P,
            "an Integer seed 2**32 + 1 (cut to a C int)",
            ssp_case(
                sub(r'(<ssv:Parameter name="seed"><ssv:Integer value=")[^"]*', r"\g<1>4294967297"),
                names=("case.ssp", "seed"),
            ),
        ),
        Case(
            P,
            "the law type 99",
            ssp_case(
                sub(r'(<ssv:Parameter name="type"><ssv:Integer value=")[^"]*', r"\g<1>99"),
                expect="not_ok",
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "a binding's source a secret file",
            lambda w: ssp_case(
                lambda t: t.replace("<ssd:ParameterBinding>", f'<ssd:ParameterBinding source="{secret(w)}">', 1),
                names=("case.ssp",),
                expect="handled",
            )(w),
        ),
        Case(
            P,
            "a binding's source ../../x.ssv",
            ssp_case(
                lambda t: t.replace("<ssd:ParameterBinding>", '<ssd:ParameterBinding source="../../x.ssv">', 1),
                names=("case.ssp",),
                expect="handled",
            ),
        ),
        Case(
            P,
            "a bench parameter -1 (tau_valve)",
            ssp_case(
                sub(r'(<ssv:Parameter name="tau_valve"><ssv:Real value=")[^"]*', r"\g<1>-1"),
                expect="not_ok",
                names=("case.ssp",),
            ),
        ),
        Case(P, "a sound archive (control)", ssp_case(expect="ok")),
    ]
    # issue 26's SSP reading: counted apart
    pend = [
        Case(
            P,
            "an FMU for another platform only",
            ssp_case(
                replace=inner_fmu(
                    infos=[],
                    drop=("binaries/linux64/PaperReference.so",),
                    extra={"binaries/win64/PaperReference.dll": b"MZ"},
                ),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an FMU with no binaries",
            ssp_case(replace=inner_fmu(drop=("binaries/linux64/PaperReference.so",)), names=("case.ssp",)),
        ),
        Case(
            P,
            "a Model-Exchange-only FMU",
            ssp_case(
                replace=inner_fmu(
                    replace_md=lambda md: re.sub(
                        r"<CoSimulation.*?</CoSimulation>", '<ModelExchange modelIdentifier="PaperReference"/>', md,
                        flags=re.S,
                    )
                ),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an FMI 1.0 FMU",
            ssp_case(
                replace=inner_fmu(replace_md=lambda md: md.replace('fmiVersion="2.0"', 'fmiVersion="1.0"')),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an FMI 3.0 FMU",
            ssp_case(
                replace=inner_fmu(replace_md=lambda md: md.replace('fmiVersion="2.0"', 'fmiVersion="3.0"')),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "an invalid modelDescription (not XML)",
            ssp_case(replace=inner_fmu(replace_md="<<not xml"), names=("case.ssp",)),
        ),
        Case(
            P,
            "a modelDescription missing",
            ssp_case(replace=inner_fmu(drop=("modelDescription.xml",)), names=("case.ssp",)),
        ),
        Case(
            P,
            "a modelDescription secret text",
            ssp_case(replace=inner_fmu(replace_md=SECRET), names=("case.ssp",)),
        ),
        Case(
            P,
            "an algebraic loop (feedthrough wired back)",
            lambda w: (
                foreign_two(
                    shared().fmu(0, name="loop.fmu", description=faulty_description(0, deps="1")),
                    shared().fmu(0, name="loop.fmu", description=faulty_description(0, deps="1")),
                    [("a", "y", "b", "x"), ("b", "y", "a", "x")],
                )(w / "case.ssp"),
                Spec(["run", "case.ssp", "--out", "out"], names=("case.ssp",)),
            )[1],
        ),
        Case(
            P,
            "an Integer connection",
            ssp_case(
                lambda t: t.replace(
                    "</ssd:Connections>",
                    '<ssd:Connection startElement="controller" startConnector="type" '
                    'endElement="bench" endConnector="u"/></ssd:Connections>',
                ),
                names=("case.ssp",),
            ),
        ),
        Case(
            P,
            "a Boolean connector wired to a Real",
            ssp_case(
                lambda t: t.replace(
                    '<ssd:Connector name="u" kind="output"><ssc:Real/>',
                    '<ssd:Connector name="u" kind="output"><ssc:Boolean/>',
                ),
                names=("case.ssp",),
                expect="handled",
            ),
        ),
    ]
    return c + pend


_SSD: str | None = None


def shared_ssd() -> str:
    global _SSD
    if _SSD is None:
        with zipfile.ZipFile(shared().base_ssp()) as z:
            _SSD = z.read("SystemStructure.ssd").decode()
    return _SSD


def corrupt_entry(src: Path) -> bytes:
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as z:
        info = z.getinfo("resources/PaperReference.fmu")
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    data[at : at + 16] = b"\x00" * 16
    return bytes(data)


def outer_bomb(src: Path, dst: Path) -> None:
    shutil.copy(src, dst)
    with (
        zipfile.ZipFile(dst, "a", zipfile.ZIP_DEFLATED) as zf,
        zf.open("resources/zeros.bin", "w", force_zip64=True) as f,
    ):
        block = bytes(1 << 24)
        for _ in range(66):  # 1.1 GB
            f.write(block)


def many_entries(src: Path, dst: Path) -> None:
    shutil.copy(src, dst)
    with zipfile.ZipFile(dst, "a") as zf:
        for i in range(100_000):
            zf.writestr(f"resources/n/{i}", b"")


def foreign_cases() -> list[Case]:
    F = "foreign FMU"

    def run(
        fault: int, expect: str, call: str = "", step: int = 25_000, sig=None, timeout: float = 90, whole: bool = True
    ) -> Callable[[Path], Spec]:
        def build(work: Path) -> Spec:
            archive = shared().faulty(fault, step)
            shutil.copy(archive, work / "f.ssp")

            def check(wk: Path, o: Outcome) -> str | None:
                if call and call not in "\n".join(lines_of(o.stderr)):
                    return f"the line does not name {call!r}: {lines_of(o.stderr)[:2]}"
                return None

            return Spec(["run", "f.ssp", "--out", "out"], expect=expect, signal=sig, timeout=timeout, check=check)

        return build

    T = signal.SIGTERM
    return [
        Case(F, "abort in fmi2Instantiate", run(1, "failed", "fmi2Instantiate")),
        Case(F, "NULL written in fmi2DoStep", run(2, "failed", "fmi2DoStep")),
        Case(F, "exit(3) in fmi2DoStep", run(6, "failed", "fmi2DoStep")),
        Case(F, "abort in fmi2DoStep", run(7, "failed", "fmi2DoStep")),
        Case(F, "SIGFPE in fmi2DoStep", run(8, "failed", "fmi2DoStep")),
        Case(F, "endless recursion in fmi2DoStep", run(18, "failed", "fmi2DoStep")),
        Case(F, "SIGKILL of itself in fmi2DoStep", run(19, "failed", "fmi2DoStep")),
        Case(F, "exit(0) in fmi2DoStep", run(20, "failed", "fmi2DoStep")),
        Case(F, "every descriptor closed in fmi2DoStep", run(21, "failed", "faulty")),
        Case(F, "a crash at the first step", run(2, "failed", "fmi2DoStep", step=0)),
        Case(F, "fmi2DoStep returns fmi2Error", run(9, "failed", "faulty")),
        Case(F, "fmi2DoStep returns fmi2Fatal", run(10, "failed", "faulty")),
        Case(F, "fmi2DoStep returns fmi2Discard", run(23, "not_ok", "faulty")),
        Case(F, "fmi2DoStep returns fmi2Pending", run(26, "not_ok", "faulty")),
        Case(F, "y = NaN from a step on", run(11, "handled")),
        Case(F, "NULL written in fmi2SetupExperiment", run(12, "failed", "faulty")),
        Case(F, "abort in fmi2EnterInitializationMode", run(13, "failed", "faulty")),
        Case(F, "abort in fmi2ExitInitializationMode", run(14, "failed", "faulty")),
        Case(F, "fmi2Instantiate returns NULL", run(15, "failed", "faulty")),
        Case(F, "NULL written in fmi2GetReal", run(16, "failed", "faulty")),
        Case(F, "NULL written in fmi2SetReal", run(17, "failed", "faulty")),
        Case(F, "text on stdout and stderr every step", run(22, "handled")),
        Case(F, "abort in fmi2Terminate (after the run)", run(4, "ok", "fmi2Terminate")),
        Case(F, "NULL written in fmi2FreeInstance", run(5, "ok", "fmi2FreeInstance")),
        Case(F, "a hang in fmi2DoStep, SIGTERM", run(3, "interrupted", "fmi2DoStep", sig=(6.0, T), timeout=40)),
        Case(
            F, "a hang in fmi2DoStep, SIGINT", run(3, "interrupted", "fmi2DoStep", sig=(6.0, signal.SIGINT), timeout=40)
        ),
        Case(F, "a hang in fmi2Instantiate, SIGTERM", run(25, "interrupted", sig=(4.0, T), timeout=40)),
        Case(F, "a hang in fmi2Terminate (after the run)", run(24, "ok", "fmi2Terminate", timeout=40)),
        Case(F, "a sound pair (control)", run(0, "ok")),
    ]


def controller_cases() -> list[Case]:
    """The controller FMU under corrupted serialized states and hostile inputs: each case is one
    outcome of tests/fmu/scripts/controller_faults.py (a forked child per case, under an alarm);
    refused (fmi2Error with a message) and finite (fmi2OK, finite outputs) are handled."""
    C = "controller FMU"
    script = ROOT / "tests" / "fmu" / "scripts" / "controller_faults.py"
    cases: list[Case] = []
    runs = (
        [("random", "60", "2512")]
        + [("field", f, "-1") for f in ("policy", "mode", "n_levels", "n_filter", "started", "corrupts", "delay")]
        + [("field", "n_levels", "2147483647"), ("field", "n_filter", "100"), ("huge-input",), ("huge-step",)]
    )
    for args in runs:
        label = " ".join(args)

        def build(work: Path, args=args) -> Spec:
            fmu = ROOT / "build" / "fmus" / "SlidingModeController.fmu"
            code = (
                f"import subprocess, sys, json\n"
                f"p = subprocess.run([sys.executable, {str(script)!r}, {str(fmu)!r}, *{list(args)!r}], "
                f"capture_output=True, text=True, timeout=600)\n"
                "if p.returncode: print('cosim-faults: script failed: ' + p.stderr[-300:].replace(chr(10), ' '), "
                "file=sys.stderr); sys.exit(1)\n"
                "r = json.loads(p.stdout)\n"
                "bad = {k: v for k, v in r['results'].items() if v not in ('refused', 'finite')}\n"
                "print(json.dumps({'n': len(r['results']), 'bad': bad, 'counts': __import__('collections')"
                ".Counter(r['results'].values())}))\n"
            )
            return Spec(code=code, expect="ok", out=None, timeout=300, quiet_ok=True)

        cases.append(Case(C, label, build))
    # the controller FMU inside the shipped system, with hostile parameters through its archive
    for name, value in (("k1", "1e308"), ("lam", "1e308"), ("u_max", "1e-308"), ("eps_s", "0"), ("L", "1e308")):
        cases.append(
            Case(
                C,
                f"SSP binding {name}={value}",
                ssp_case(
                    sub(rf'(<ssv:Parameter name="{name}"><ssv:Real value=")[^"]*', rf"\g<1>{value}"),
                    expect="handled",
                    names=("case.ssp",),
                ),
            )
        )
    return cases


def expand_controller(case: Case, outcome: Outcome) -> list[tuple[str, str, str]]:
    """The script's report as one verdict per corruption."""
    try:
        report = json.loads(outcome.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return []
    rows = []
    for i in range(report["n"] - len(report["bad"])):
        rows.append((f"{case.name} #{i}", "handled", "refused or finite"))
    for k, v in report["bad"].items():
        rows.append((f"{case.name}: {k}", "bad", v))
    return rows


def calibration_cases() -> list[Case]:
    K = "calibration"
    head = "name: c\ntrace: trace.csv\nfit: [y, p_P, p_N]\nparameters:\n  bench.F_c: [0.0, 150.0]\n"
    opt = "optimizer: {method: least_squares, evaluations: 2}\n"

    def cal(
        yaml_text: str | None = None,
        trace: str | bytes | None = None,
        names=("cal.yaml",),
        argv: tuple[str, ...] = ("--in-process",),
        expect="bad_input",
        cmd="calibrate",
    ) -> Callable[[Path], Spec]:
        def build(work: Path) -> Spec:
            write(work, "cal.yaml", yaml_text if yaml_text is not None else head + opt)
            if trace is None:
                write(work, "trace.csv", "\n".join(shared().trace_rows()) + "\n")
            elif trace != "":
                write(work, "trace.csv", trace(work) if callable(trace) else trace)
            args = [cmd, "cal.yaml"] + (["--out", "out", *argv] if cmd == "calibrate" else [])
            return Spec(args, expect=expect, names=names, timeout=120)

        return build

    def rows(edit: Callable[[list[list[str]], list[str]], None], n: int = 400) -> Callable[[Path], str]:
        def make(work: Path) -> str:
            lines = shared().trace_rows(n)
            names = lines[0].split(",")
            body = [ln.split(",") for ln in lines[1:]]
            edit(body, names)
            return ",".join(names) + "\n" + "".join(",".join(r) + "\n" for r in body)

        return make

    def col(name: str, fn: Callable[[float], float], at: slice = slice(None)):
        def edit(body, names):
            j = names.index(name)
            for r in body[at]:
                r[j] = repr(fn(float(r[j])))

        return edit

    def cell(i: int, name: str, value: str):
        def edit(body, names):
            body[i][names.index(name)] = value

        return edit

    def drop_col(name: str):
        def edit(body, names):
            j = names.index(name)
            del names[j]
            for r in body:
                del r[j]

        return edit

    def good(w):
        return "\n".join(shared().trace_rows()) + "\n"

    def y_(t):
        return head.replace("name: c\n", "name: c\n" + t)

    cases = [
        Case(K, "y in millimetres", cal(trace=rows(col("y", lambda v: v * 1e3)), names=("trace.csv", "y"))),
        Case(
            K,
            "a command of +50 V",
            cal(trace=rows(col("u", lambda v: 50.0, slice(300, 301))), names=("trace.csv", "u")),
        ),
        Case(
            K,
            "pressures in bar",
            cal(
                trace=rows(
                    lambda b, n: [col(c, lambda v: v * 1e-5)(b, n) for c in ("p_P", "p_N", "p_P_load", "p_N_load")]
                ),
                names=("trace.csv", "p_P"),
            ),
        ),
        Case(
            K, "a late y of 0.5 m", cal(trace=rows(col("y", lambda v: 0.5, slice(350, 351))), names=("trace.csv:352",))
        ),
        Case(
            K,
            "a pressure of 0 Pa",
            cal(trace=rows(col("p_N", lambda v: 0.0, slice(10, 11))), names=("trace.csv", "p_N")),
        ),
        Case(
            K,
            "a negative pressure",
            cal(trace=rows(col("p_P_load", lambda v: -1e5, slice(5, 6))), names=("trace.csv", "p_P_load")),
        ),
        Case(
            K,
            "a command of -1e308",
            cal(trace=rows(col("u", lambda v: -1e308, slice(20, 21))), names=("trace.csv", "u")),
        ),
        Case(K, "a NaN cell", cal(trace=rows(cell(30, "y", "nan")), names=("trace.csv", "y"))),
        Case(K, "an empty cell", cal(trace=rows(cell(30, "y", "")), names=("trace.csv",))),
        Case(K, "a word in a cell", cal(trace=rows(cell(30, "u", "high")), names=("trace.csv",))),
        Case(K, "a hex float cell", cal(trace=rows(cell(30, "u", "0x1p-3")), names=("trace.csv",), expect="handled")),
        Case(K, "a short row", cal(trace=rows(lambda b, n: b[40].pop()), names=("trace.csv",))),
        Case(K, "missing column time", cal(trace=rows(drop_col("time")), names=("trace.csv", "time"))),
        Case(K, "missing column y (fitted)", cal(trace=rows(drop_col("y")), names=("trace.csv", "y"))),
        Case(
            K,
            "a duplicate column",
            cal(
                trace=rows(lambda b, n: (n.append("y"), [r.append(r[n.index("y")]) for r in b])),
                names=("trace.csv", "y"),
            ),
        ),
        Case(
            K,
            "an extra column",
            cal(trace=rows(lambda b, n: (n.append("extra"), [r.append("1.0") for r in b])), expect="handled"),
        ),
        Case(K, "header only", cal(trace=lambda w: shared().trace_rows()[0] + "\n", names=("trace.csv",))),
        Case(K, "an empty trace", cal(trace=b"", names=("trace.csv",))),
        Case(K, "only a BOM", cal(trace=b"\xef\xbb\xbf", names=("trace.csv",))),
        Case(K, "one row", cal(trace=lambda w: "\n".join(shared().trace_rows(1)) + "\n", names=("trace.csv",))),
        Case(K, "time decreasing", cal(trace=rows(lambda b, n: b.reverse()), names=("trace.csv", "time"))),
        Case(
            K,
            "time repeated",
            cal(trace=rows(lambda b, n: b.__setitem__(51, list(b[50]))), names=("trace.csv", "time")),
        ),
        Case(
            K,
            "time irregular",
            cal(trace=rows(cell(60, "time", "0.0605")), names=("trace.csv", "time"), expect="handled"),
        ),
        Case(K, "time starting at -5", cal(trace=rows(col("time", lambda v: v - 5.0)), expect="handled")),
        Case(
            K,
            "time in milliseconds",
            cal(trace=rows(col("time", lambda v: v * 1e3)), expect="handled", names=("trace.csv",)),
        ),
        Case(K, "semicolons", cal(trace=lambda w: good(w).replace(",", ";"), names=("trace.csv",))),
        Case(
            K,
            "decimal commas",
            cal(
                trace=lambda w: (
                    "\n".join(ln.replace(",", ";").replace(".", ",") for ln in shared().trace_rows()) + "\n"
                ),
                names=("trace.csv",),
            ),
        ),
        Case(K, "CRLF line ends", cal(trace=lambda w: good(w).replace("\n", "\r\n").encode(), expect="handled")),
        Case(
            K,
            "quoted header",
            cal(trace=lambda w: good(w).replace("time,", '"time",', 1), expect="handled", names=("trace.csv",)),
        ),
        Case(
            K, "a comment line", cal(trace=lambda w: "# recorded\n" + good(w), expect="handled", names=("trace.csv",))
        ),
        Case(K, "not UTF-8", cal(trace=lambda w: good(w).encode() + b"\xff\xfe\n", names=("trace.csv",))),
        Case(K, "binary garbage", cal(trace=bytes(range(256)) * 40, names=("trace.csv",))),
        Case(
            K,
            "a 60 MB trace",
            cal(
                trace=lambda w: (
                    good(w)
                    + "".join(f"{6.0 + i * 1e-3!r},0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0\n" for i in range(1_000_000))
                ),
                names=("trace.csv",),
                expect="handled",
            ),
        ),
        Case(
            K,
            "trace a directory",
            lambda w: ((w / "adir").mkdir(), cal(head.replace("trace.csv", "adir") + opt, names=("adir",))(w))[1],
        ),
        Case(K, "trace /dev/null", cal(head.replace("trace.csv", "/dev/null") + opt, names=("/dev/null",))),
        Case(K, "trace /dev/zero", cal(head.replace("trace.csv", "/dev/zero") + opt, names=("/dev/zero",))),
        Case(K, "trace missing", cal(head.replace("trace.csv", "missing.csv") + opt, names=("missing.csv",))),
        Case(
            K,
            "trace a secret file",
            lambda w: (secret(w), multi(cal(head.replace("trace.csv", "shadow") + opt, names=("shadow",))(w)))[1],
        ),
        Case(K, "trace the calibration itself", cal(head.replace("trace.csv", "cal.yaml") + opt, names=("cal.yaml",))),
        Case(
            K,
            "trace a FIFO",
            lambda w: (
                os.mkfifo(w / "fifo.csv"),
                Spec(
                    ["calibrate", "cal.yaml", "--in-process", "--out", "out"],
                    expect="handled",
                    names=("fifo.csv",),
                    timeout=40,
                ),
                write(w, "cal.yaml", head.replace("trace.csv", "fifo.csv") + opt),
            )[1],
        ),
        Case(
            K,
            "a UTF-8 BOM (accepted)",
            cal(trace=lambda w: b"\xef\xbb\xbf" + good(w).encode(), cmd="validate", expect="ok"),
        ),
        # the calibration file
        Case(K, "an unknown parameter", cal(head.replace("bench.F_c", "bench.nope") + opt, names=("bench.nope",))),
        Case(
            K,
            "a controller parameter in trace mode",
            cal(head.replace("bench.F_c", "controller.k1") + opt, names=("controller.k1",), expect="handled"),
        ),
        Case(K, "bounds reversed", cal(head.replace("[0.0, 150.0]", "[150.0, 0.0]") + opt, names=("bench.F_c",))),
        Case(K, "bounds NaN", cal(head.replace("[0.0, 150.0]", "[.nan, 150.0]") + opt, names=("bench.F_c",))),
        Case(K, "bounds equal", cal(head.replace("[0.0, 150.0]", "[5.0, 5.0]") + opt, names=("bench.F_c",))),
        Case(
            K,
            "bounds outside the plausible (negative friction)",
            cal(head.replace("[0.0, 150.0]", "[-50.0, 150.0]") + opt, names=("bench.F_c",)),
        ),
        Case(K, "bounds strings", cal(head.replace("[0.0, 150.0]", "[a, 150.0]") + opt, names=("bench.F_c",))),
        Case(K, "no parameters", cal(head.split("parameters:")[0] + "parameters: {}\n" + opt, names=("parameters",))),
        Case(K, "fit an unknown column", cal(head.replace("fit: [y, p_P, p_N]", "fit: [y, zz]") + opt, names=("zz",))),
        Case(K, "fit empty", cal(head.replace("fit: [y, p_P, p_N]", "fit: []") + opt, names=("fit",))),
        Case(
            K,
            "fit twice y",
            cal(head.replace("fit: [y, p_P, p_N]", "fit: [y, y]") + opt, names=("fit",), expect="handled"),
        ),
        Case(K, "optimizer unknown", cal(head + "optimizer: {method: guess, evaluations: 2}\n", names=("method",))),
        Case(
            K,
            "evaluations 0",
            cal(head + "optimizer: {method: least_squares, evaluations: 0}\n", names=("evaluations",)),
        ),
        Case(
            K,
            "evaluations 1e12",
            cal(
                head + "optimizer: {method: least_squares, evaluations: 1000000000000}\n",
                names=("evaluations",),
                expect="handled",
            ),
        ),
        Case(
            K,
            "evaluations a string",
            cal(head + "optimizer: {method: least_squares, evaluations: many}\n", names=("evaluations",)),
        ),
        Case(K, "start_samples -1", cal(head + opt + "start_samples: -1\n", names=("start_samples",))),
        Case(K, "start_samples beyond the rows", cal(head + opt + "start_samples: 5000\n", names=("start_samples",))),
        Case(K, "trace and targets both", cal(head + opt + "targets: {energy: 1.0}\n", names=("cal.yaml",))),
        Case(K, "an unknown top key", cal(head + opt + "colour: blue\n", names=("colour",))),
        Case(K, "a bench key unknown", cal(y_("bench: {nope: 1}\n") + opt, names=("nope",))),
        Case(K, "a bench value a string", cal(y_("bench: {F_s: much}\n") + opt, names=("F_s",))),
        Case(K, "name missing", cal(head.replace("name: c\n", "") + opt, names=("name",), expect="handled")),
        Case(
            K,
            "name ../../up without --out",
            lambda w: (
                write(w, "trace.csv", good(w)),
                write(w, "cal.yaml", head.replace("name: c", "name: ../../up") + opt),
                Spec(
                    ["calibrate", "cal.yaml", "--in-process"],
                    expect="handled",
                    names=("name",),
                    out="results",
                    timeout=120,
                ),
            )[2],
        ),
        Case(K, "an alias bomb", cal(ALIAS_BOMB, names=("cal.yaml",))),
        Case(K, "calibration not UTF-8", cal((head + opt).encode() + b"# \xff\n", names=("cal.yaml",))),
        Case(K, "calibration with a BOM", cal(b"\xef\xbb\xbf" + (head + opt).encode(), cmd="validate", expect="ok")),
        Case(K, "calibration empty", cal("", names=("cal.yaml",))),
        Case(
            K,
            "calibration a secret file (validate)",
            lambda w: (write(w, "s.yaml", SECRET), Spec(["validate", "s.yaml"], names=("s.yaml",), multi=True))[1],
        ),
        Case(
            K,
            "calibration a secret file",
            lambda w: (
                write(w, "cal.yaml", SECRET),
                Spec(["calibrate", "cal.yaml", "--in-process", "--out", "out"], names=("cal.yaml",), multi=True),
            )[1],
        ),
        Case(
            K, "calibration missing", lambda w: Spec(["calibrate", "nope.yaml", "--out", "out"], names=("nope.yaml",))
        ),
        Case(
            K,
            "metrics mode: a missing scenario",
            cal(
                "name: c\ntargets:\n  - scenario: nowhere.yaml\n    metrics: {energy: {target: 1.0}}\n"
                "parameters:\n  bench.F_c: [0.0, 150.0]\n" + opt,
                names=("nowhere",),
            ),
        ),
        Case(
            K,
            "metrics mode: an unknown metric",
            cal(
                f"name: c\ntargets:\n  - scenario: {ROOT}/scenarios/paper/switching.yaml\n"
                "    metrics: {happiness: {target: 1.0}}\nparameters:\n  bench.u_db: [0.0, 0.5]\n" + opt,
                names=("happiness",),
            ),
        ),
        Case(
            K,
            "metrics mode: a NaN target",
            cal(
                f"name: c\ntargets:\n  - scenario: {ROOT}/scenarios/paper/switching.yaml\n"
                "    metrics: {energy: {target: .nan}}\nparameters:\n  bench.u_db: [0.0, 0.5]\n" + opt,
                names=("energy",),
            ),
        ),
        Case(
            K,
            "metrics mode: a secret as the scenario",
            lambda w: (
                secret(w),
                cal(
                    "name: c\ntargets:\n  - scenario: shadow\n    metrics: {energy: {target: 1.0}}\nparameters:\n"
                    "  bench.F_c: [0.0, 150.0]\n" + opt,
                    names=("shadow",),
                )(w).__class__
                and multi(
                    cal(
                        "name: c\ntargets:\n  - scenario: shadow\n    metrics: {energy: {target: 1.0}}\nparameters:\n"
                        "  bench.F_c: [0.0, 150.0]\n" + opt,
                        names=("shadow",),
                    )(w)
                ),
            )[1],
        ),
        # the command line
        Case(K, "--workers 0", cal(argv=("--workers", "0"), names=("--workers",))),
        Case(K, "--workers -1", cal(argv=("--workers", "-1"), names=("--workers",))),
        Case(K, "--workers 1000000000", cal(argv=("--workers", "1000000000"), names=("--workers",))),
        Case(K, "--workers 150", cal(argv=("--workers", "150"), names=("--workers",))),
        Case(K, "--scheduler 'not a url'", cal(argv=("--scheduler", "not a url"), names=("--scheduler",))),
        Case(K, "--scheduler tcp://host:port", cal(argv=("--scheduler", "tcp://host:port"), names=("--scheduler",))),
        Case(
            K,
            "--scheduler unreachable",
            cal(argv=("--scheduler", "tcp://127.0.0.1:9", "--timeout", "3"), expect="not_ok", names=("127.0.0.1:9",)),
        ),
        Case(K, "--timeout 0", cal(argv=("--timeout", "0"), names=("--timeout",))),
        Case(
            K,
            "--in-process and --scheduler",
            cal(argv=("--in-process", "--scheduler", "tcp://127.0.0.1:9"), names=("--scheduler",)),
        ),
        Case(
            K,
            "--out a file",
            lambda w: (
                write(w, "f", "x"),
                write(w, "trace.csv", good(w)),
                write(w, "cal.yaml", head + opt),
                Spec(["calibrate", "cal.yaml", "--in-process", "--out", "f"], "refused", ("f",), out=None),
            )[3],
        ),
        Case(K, "two calibrations into one --out", two_calibrations),
        Case(K, "a full disk", lambda w: full_disk(w, "calibrate cal.yaml --in-process", head + opt)),
        Case(K, "a sound calibration (control)", cal(expect="ok")),
    ]
    return cases


def two_calibrations(work: Path) -> Spec:
    """A calibration holds its --out (started first, a long one); a second into it is refused."""
    good = "\n".join(shared().trace_rows()) + "\n"
    head = "name: c\ntrace: trace.csv\nfit: [y, p_P, p_N]\nparameters:\n  bench.F_c: [0.0, 150.0]\n"
    write(work, "trace.csv", good)
    write(work, "cal.yaml", head + "optimizer: {method: least_squares, evaluations: 2}\n")
    write(work, "long.csv", "\n".join(shared().trace_rows(6000)) + "\n")  # the whole recording: a long fit
    write(
        work,
        "long.yaml",
        head.replace("trace.csv", "long.csv") + "optimizer: {method: least_squares, evaluations: 400}\n",
    )
    script = (
        f"mkdir -p {work}/mnt && cd {work} && ({PY} -m cosim calibrate long.yaml --in-process --out out "
        f"> mnt/first.out 2>&1 & echo $! > mnt/first.pid; sleep 3; "
        f"{PY} -m cosim calibrate cal.yaml --in-process --out out; rc=$?; "
        f"kill -TERM $(cat mnt/first.pid); wait; exit $rc)"
    )

    def check(wk: Path, o: Outcome) -> str | None:
        first = (wk / "mnt" / "first.out").read_text() if (wk / "mnt" / "first.out").exists() else ""
        if "Traceback" in first:
            return "the first calibration gave a traceback when stopped"
        if "interrupted by SIGTERM" not in first:
            return f"the first calibration was not running when the second started: {first.strip()[-120:]}"
        return None

    return Spec(shell=script, expect="refused", names=("out",), check=check, timeout=120, foreign_out=True)


def full_disk(work: Path, cmd: str, cal_text: str | None = None, size: str = "100k") -> Spec:
    """``cosim cmd --out mnt/out`` on a tmpfs of ``size`` (a mount namespace of its own)."""
    if cal_text is not None:
        write(work, "trace.csv", "\n".join(shared().trace_rows()) + "\n")
        write(work, "cal.yaml", cal_text)
    (work / "mnt").mkdir()
    script = (
        f"mount -t tmpfs -o size={size} tmpfs {work}/mnt && cd {work} && {PY} -m cosim {cmd} --out mnt/out; "
        f"rc=$?; find mnt -name '.*' -type f | sed 's/^/LEFT: /'; exit $rc"
    )

    def check(wk: Path, o: Outcome) -> str | None:
        left = [ln for ln in o.stdout.splitlines() if ln.startswith("LEFT: ")]
        return f"temporary files left on the full disk: {left[:3]}" if left else None

    return Spec(shell=script, expect="not_ok", names=("mnt/out",), out="mnt", check=check, timeout=300)


def sweep_cases() -> list[Case]:
    W = "sweep"
    head = "name: s\nbase: paper/switching.yaml\noverrides: {duration: 0.02, output: {plots: false}}\n"
    grid = "grid:\n  controller.k1: [2000.0, 3000.0]\n"

    def sw(
        text: str,
        names=("sw.yaml",),
        argv: tuple[str, ...] = ("--in-process",),
        expect="bad_input",
        timeout: float = 120,
        sig=None,
    ) -> Callable[[Path], Spec]:
        def build(work: Path) -> Spec:
            write(work, "sw.yaml", text)
            return Spec(
                ["sweep", "sw.yaml", "--out", "out", *argv], expect=expect, names=names, timeout=timeout, signal=sig
            )

        return build

    return [
        Case(W, "grid values not a list", sw(head + "grid:\n  controller.k1: 5\n", names=("controller.k1",))),
        Case(W, "grid key unknown", sw(head + "grid:\n  controller.nope: [1.0]\n", names=("controller.nope",))),
        Case(W, "grid value impossible", sw(head + "grid:\n  controller.k1: [-1.0]\n", names=("k1",))),
        Case(W, "grid value NaN", sw(head + "grid:\n  controller.k1: [.nan]\n", names=("k1",))),
        Case(W, "grid empty", sw(head + "grid: {}\n", names=("grid",))),
        Case(W, "grid empty list", sw(head + "grid:\n  controller.k1: []\n", names=("controller.k1",))),
        Case(
            W,
            "grid of 1e12 points",
            sw(
                head
                + "grid:\n"
                + "".join(
                    f"  {k}: [{', '.join(str(1000.0 + i) for i in range(100))}]\n"
                    for k in (
                        "controller.k1",
                        "controller.k2",
                        "controller.lam",
                        "controller.u_max",
                        "bench.F_c",
                        "bench.u_db",
                    )
                ),
                names=("sw.yaml",),
            ),
        ),
        Case(
            W,
            "montecarlo unknown distribution",
            sw(
                head + "monte_carlo:\n  count: 3\n  seed: 1\n  parameters:\n    bench.F_c: {weird: [1, 2]}\n",
                names=("weird",),
            ),
        ),
        Case(
            W,
            "montecarlo samples 0",
            sw(
                head + "monte_carlo:\n  count: 0\n  seed: 1\n  parameters:\n    bench.F_c: {uniform: [1, 2]}\n",
                names=("count",),
            ),
        ),
        Case(
            W,
            "montecarlo samples 1e12",
            sw(
                head + "monte_carlo:\n  count: 1000000000000\n  seed: 1\n  parameters:\n"
                "    bench.F_c: {uniform: [1, 2]}\n",
                names=("count",),
            ),
        ),
        Case(W, "base missing", sw(head.replace("paper/switching.yaml", "nowhere.yaml") + grid, names=("nowhere",))),
        Case(
            W,
            "base a directory",
            lambda w: (
                (w / "adir").mkdir(),
                sw(head.replace("paper/switching.yaml", "adir") + grid, names=("adir",))(w),
            )[1],
        ),
        Case(
            W,
            "base a secret file",
            lambda w: (
                secret(w),
                multi(sw(head.replace("paper/switching.yaml", "shadow") + grid, names=("shadow",))(w)),
            )[1],
        ),
        Case(
            W,
            "base the sweep itself",
            lambda w: multi(sw(head.replace("paper/switching.yaml", "sw.yaml") + grid, names=("sw.yaml",))(w)),
        ),
        Case(W, "overrides impossible", sw(head.replace("duration: 0.02", "duration: -3") + grid, names=("duration",))),
        Case(W, "an alias bomb", sw(ALIAS_BOMB)),
        Case(
            W,
            "not UTF-8",
            (
                lambda w: (
                    write(w, "sw.yaml", (head + grid).encode() + b"# \xff\n"),
                    Spec(["sweep", "sw.yaml", "--out", "out", "--in-process"], names=("sw.yaml",)),
                )[1]
            ),
        ),
        Case(
            W,
            "both grid and montecarlo",
            sw(
                head + grid + "monte_carlo:\n  count: 2\n  seed: 1\n  parameters:\n    bench.F_c: {uniform: [1, 2]}\n",
                names=("sw.yaml",),
                expect="handled",
            ),
        ),
        Case(W, "sweep missing", lambda w: Spec(["sweep", "nope.yaml", "--out", "out"], names=("nope.yaml",))),
        Case(W, "--workers 0", sw(head + grid, names=("--workers",), argv=("--workers", "0"))),
        Case(W, "--workers -1", sw(head + grid, names=("--workers",), argv=("--workers", "-1"))),
        Case(W, "--workers huge", sw(head + grid, names=("--workers",), argv=("--workers", "1000000000"))),
        Case(W, "--workers 150", sw(head + grid, names=("--workers",), argv=("--workers", "150"))),
        Case(W, "--scheduler 'not a url'", sw(head + grid, names=("--scheduler",), argv=("--scheduler", "not a url"))),
        Case(
            W,
            "--scheduler tcp://127.0.0.1",
            sw(head + grid, names=("--scheduler",), argv=("--scheduler", "tcp://127.0.0.1")),
        ),
        Case(
            W,
            "--scheduler unreachable",
            sw(
                head + grid,
                names=("127.0.0.1:9",),
                expect="not_ok",
                argv=("--scheduler", "tcp://127.0.0.1:9", "--timeout", "3"),
            ),
        ),
        Case(W, "--timeout -1", sw(head + grid, names=("--timeout",), argv=("--timeout", "-1"))),
        Case(
            W,
            "--out a file",
            lambda w: (
                write(w, "f", "x"),
                write(w, "sw.yaml", head + grid),
                Spec(["sweep", "sw.yaml", "--in-process", "--out", "f"], "refused", ("f",), out=None),
            )[2],
        ),
        Case(
            W,
            "--out read-only",
            lambda w: (
                write(w, "sw.yaml", head + grid),
                (w / "mnt").mkdir(),
                Spec(
                    shell=f"mount -t tmpfs -o ro,size=1m tmpfs {w}/mnt && cd {w} && "
                    f"{PY} -m cosim sweep sw.yaml --in-process "
                    f"--out mnt/out",
                    expect="refused",
                    names=("mnt/out",),
                    out="mnt",
                ),
            )[2],
        ),
        Case(
            W,
            "a full disk",
            lambda w: (write(w, "sw.yaml", head + grid), full_disk(w, "sweep sw.yaml --in-process", size="40k"))[1],
        ),
        Case(
            W,
            "two sweeps into one --out",
            lambda w: (
                write(w, "sw.yaml", head + grid),
                Spec(
                    ["sweep", "sw.yaml", "--in-process", "--out", "out"],
                    "refused",
                    ("out",),
                    companion=["sweep", "sw.yaml", "--in-process", "--out", "out"],
                ),
            )[1],
        ),
        Case(
            W,
            "a sound sweep on one worker (control)",
            sw(head + grid, argv=("--workers", "1"), expect="ok", timeout=180),
        ),
    ]


def signal_cases() -> list[Case]:
    G = "signals"
    cases = []
    plots = BASE_SCENARIO.replace("plots: false", "plots: true")
    for point in ("setup", "trace", "figures"):
        for sig in (signal.SIGINT, signal.SIGTERM):

            def build(work: Path, point=point, sig=sig) -> Spec:
                scenario(work, plots)
                return Spec(["run", "s.yaml", "--out", "out"], "interrupted", signal=(point, sig))

            cases.append(Case(G, f"run FILE.yaml at {point}, {sig.name}", build))
    for point in ("setup", "trace"):
        for sig in (signal.SIGINT, signal.SIGTERM):

            def build(work: Path, point=point, sig=sig) -> Spec:
                shutil.copy(shared().base_ssp(), work / "b.ssp")
                return Spec(["run", "b.ssp", "--out", "out"], "interrupted", signal=(point, sig))

            cases.append(Case(G, f"run FILE.ssp at {point}, {sig.name}", build))
    for sig in (signal.SIGINT, signal.SIGTERM):

        def build(work: Path, sig=sig) -> Spec:  # stepping: a long archive, the signal after 5 s
            ssp_edit(shared().base_ssp(), work / "b.ssp", attr("stopTime", "1000"))
            return Spec(["run", "b.ssp", "--out", "out"], "interrupted", signal=(5.0, sig))

        cases.append(Case(G, f"run FILE.ssp while stepping, {sig.name}", build))
    head = (
        "name: s\nbase: paper/switching.yaml\noverrides: {duration: 0.02, output: {plots: true}}\n"
        "grid:\n  controller.k1: [2000.0, 3000.0]\n"
    )
    for point in ("setup", "trace", "figures"):
        for sig in (signal.SIGINT, signal.SIGTERM):

            def build(work: Path, point=point, sig=sig) -> Spec:
                write(work, "sw.yaml", head)
                return Spec(
                    ["sweep", "sw.yaml", "--in-process", "--out", "out"],
                    "interrupted",
                    signal=(point, sig),
                    check=sweep_consistent,
                )

            cases.append(Case(G, f"sweep --in-process at {point}, {sig.name}", build))
    for sig in (signal.SIGINT, signal.SIGTERM):

        def build(work: Path, sig=sig) -> Spec:
            write(work, "sw.yaml", head)
            return Spec(
                ["sweep", "sw.yaml", "--workers", "1", "--out", "out"],
                "interrupted",
                signal=("setup", sig),
                check=sweep_consistent,
                timeout=120,
            )

        cases.append(Case(G, f"sweep --workers 1 at a run's setup, {sig.name}", build))
    cal = (
        "name: c\ntrace: trace.csv\nfit: [y, p_P, p_N]\nparameters:\n  bench.F_c: [0.0, 150.0]\n"
        "optimizer: {method: least_squares, evaluations: 400}\n"
    )
    for when in (2.0, 3.0):
        for sig in (signal.SIGINT, signal.SIGTERM):

            def build(work: Path, when=when, sig=sig) -> Spec:  # the whole 6 s recording: a long fit
                write(work, "trace.csv", "\n".join(shared().trace_rows(6000)) + "\n")
                write(work, "cal.yaml", cal)
                return Spec(
                    ["calibrate", "cal.yaml", "--in-process", "--out", "out"],
                    "interrupted",
                    signal=(when, sig),
                    timeout=120,
                )

            cases.append(Case(G, f"calibrate after {when:g} s, {sig.name}", build))
    mcal = (
        "name: c\ntargets:\n  - scenario: s.yaml\n    metrics: {energy: {target: 0.5}}\nparameters:\n"
        "  bench.u_db: [0.0, 0.5]\noptimizer: {method: least_squares, evaluations: 3}\n"
    )
    for point in ("setup", "trace"):

        def build(work: Path, point=point) -> Spec:
            scenario(work, BASE_SCENARIO)
            write(work, "cal.yaml", mcal)
            return Spec(
                ["calibrate", "cal.yaml", "--in-process", "--out", "out"],
                "interrupted",
                signal=(point, signal.SIGINT),
                timeout=120,
            )

        cases.append(Case(G, f"calibrate (metrics) at a run's {point}, SIGINT", build))
    return cases


def sweep_consistent(work: Path, outcome: Outcome) -> str | None:
    for metrics in (work / "out").glob("runs/*/metrics.json"):
        why = run_folder_problem(metrics.parent, ("ok", "failed", "interrupted"))
        if why:
            return why
    return None


def api_cases() -> list[Case]:
    A = "python API"
    return [
        Case(A, "run(duration=-1)", api("cosim.run('paper/switching', duration=-1)")),
        Case(A, "run(duration=nan)", api("cosim.run('paper/switching', duration=float('nan'))")),
        Case(A, "run(duration=inf)", api("cosim.run('paper/switching', duration=float('inf'))")),
        Case(A, "run(duration='1')", api("cosim.run('paper/switching', duration='soon')")),
        Case(A, "run(duration=1e300)", api("cosim.run('paper/switching', duration=1e300)")),
        Case(A, "run(step=0)", api("cosim.run('paper/switching', step=0.0)")),
        Case(A, "run(controller={'k1': 'abc'})", api("cosim.run('paper/switching', controller={'k1': 'abc'})")),
        Case(A, "run(controller=5)", api("cosim.run('paper/switching', controller=5)")),
        Case(A, "run(controller={'type': 'bogus'})", api("cosim.run('paper/switching', controller={'type': 'bogus'})")),
        Case(A, "run(nokey=1)", api("cosim.run('paper/switching', nokey=1)")),
        Case(A, "run(bench={'F_c': inf})", api("cosim.run('paper/switching', bench={'F_c': float('inf')})")),
        Case(A, "run(bench={'nope': 1})", api("cosim.run('paper/switching', bench={'nope': 1})")),
        Case(A, "run(seed=1.5)", api("cosim.run('paper/switching', seed=1.5)")),
        Case(A, "run('missing')", api("cosim.run('missing-scenario')")),
        Case(A, "run(123)", api("cosim.run(123)")),
        Case(A, "run(None)", api("cosim.run(None)")),
        Case(
            A,
            "run(out=a file)",
            lambda w: (write(w, "f", "x"), api("cosim.run('paper/switching', duration=0.02, out='f')")(w))[1],
        ),
        Case(A, "load(duration=-1)", api("cosim.load('paper/switching', duration=-1)")),
        Case(
            A,
            "model_copy(update=duration=-1)",
            api("cosim.load('paper/switching').model_copy(update={'duration': -1})"),
        ),
        Case(
            A,
            "model_copy(update=k1 nan)",
            api("cosim.load('paper/switching').model_copy(update={'controller': {'k1': float('nan')}})"),
        ),
        Case(A, "sweep('missing')", api("cosim.sweep('missing-sweep.yaml')")),
        Case(A, "calibrate('missing')", api("cosim.calibrate('missing-cal.yaml')")),
        Case(
            A,
            "sweep(workers=0)",
            lambda w: (
                write(w, "sw.yaml", "name: s\nbase: paper/switching.yaml\ngrid:\n  controller.k1: [2000.0]\n"),
                api("cosim.sweep('sw.yaml', workers=0)")(w),
            )[1],
        ),
        Case(A, "run(a secret file)", lambda w: (secret(w), multi(api("cosim.run('shadow')")(w)))[1]),
    ]


def all_cases() -> list[Case]:
    return (
        scenario_cases()
        + out_cases()
        + ssp_cases()
        + foreign_cases()
        + controller_cases()
        + calibration_cases()
        + sweep_cases()
        + signal_cases()
        + api_cases()
    )


# ------------------------------------------------------------------------------------------
# The pass
# ------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    global SHARED
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-k", help="only the cases whose surface or name contains this (case-insensitive)")
    p.add_argument("--list", action="store_true", help="list the cases, run nothing")
    p.add_argument("--keep", action="store_true", help="keep the cases' folders (printed at the end)")
    args = p.parse_args(argv)
    cases = all_cases()
    if args.k:
        cases = [c for c in cases if args.k.lower() in f"{c.surface} {c.name}".lower()]
    if args.list:
        for c in cases:
            print(f"{c.surface:<16} {c.name}" + (f"  [{PENDING}]" if c.pending else ""))
        return 0
    folder = Path(tempfile.mkdtemp(prefix="adversarial-"))
    SHARED = Shared(folder / "shared")
    totals: dict[tuple[str, bool], list[int]] = {}
    t0 = time.monotonic()
    try:
        for i, case in enumerate(cases):
            verdict, why, seconds, outcome = run_case(case, folder / f"{i:03d}")
            rows = [(case.name, verdict, why)]
            if case.surface == "controller FMU" and outcome is not None and not case.name.startswith("SSP"):
                rows = expand_controller(case, outcome) or rows
            for name, v, w in rows:
                t = totals.setdefault((case.surface, case.pending), [0, 0, 0])
                t[0] += 1
                t[1 if v == "handled" else 2] += 1
                tag = f" [{PENDING}]" if case.pending else ""
                print(f"{case.surface:<15} | {name[:60]:<60} | {v:<7} | {w[:200]}{tag}  ({seconds:.1f} s)", flush=True)
            if not args.keep:
                shutil.rmtree(folder / f"{i:03d}", ignore_errors=True)
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)
    print()
    print(f"{'surface':<28} {'tried':>6} {'handled':>8} {'bad':>5}")
    overall = [0, 0, 0]
    for pending in (False, True):
        for (surface, pend), (n, ok, bad) in sorted(totals.items()):
            if pend != pending:
                continue
            label = surface + (f" ({PENDING})" if pend else "")
            print(f"{label:<28} {n:>6} {ok:>8} {bad:>5}")
            if not pend:
                overall = [overall[0] + n, overall[1] + ok, overall[2] + bad]
    pending_bad = sum(b for (s, pend), (_, _, b) in totals.items() if pend)
    print(f"{'total (issue 25)':<28} {overall[0]:>6} {overall[1]:>8} {overall[2]:>5}")
    print(f"in {time.monotonic() - t0:.0f} s" + (f"; the cases' folders are in {folder}" if args.keep else ""))
    if pending_bad:
        print(f"{pending_bad} bad case(s) pending issue 26's branch (counted apart)")
    return 1 if overall[2] else 0


if __name__ == "__main__":
    sys.exit(main())
