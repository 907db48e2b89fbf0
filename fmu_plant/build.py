"""Build the project's FMI 2.0 FMUs (the bench with Model Exchange too): generate, compile, zip (docs/model.md §3).

An FMU is built from a :class:`Recipe`: its model identifier, the factory of its model (a CasADi
:class:`~fmu_plant.model.ModelDefinition` or a hand-written
:class:`~fmu_plant.handwritten.HandWrittenModel`) and the Python modules whose code makes its files.
:data:`RECIPES` holds this package's two, ``ElectropneumaticBench`` and ``LoadForcePID``;
:func:`build_fmus` builds any recipes into a folder and returns their paths by model identifier.
The project's four FMUs together (with ``PaperReference`` and ``SlidingModeController`` of
:mod:`controller.fmus`, hand-written C: the same generation of ``modelDescription.xml``,
``model_config.h`` and documentation, the sampled wrapper instead of the CasADi one, no equations
to generate) are :func:`cosim.fmus.build_all`, the layer that knows both packages. For each CasADi
model:

1. :func:`fmu_plant.codegen.generate` writes the equations' C, ``model_config.h`` and
   ``modelDescription.xml`` into ``<out_dir>/<id>/``;
2. the equations (CasADi's C, unused parameters marked by
   :func:`fmu_plant.codegen.mark_unused_parameters`) and the hand-written wrapper (with
   ``fmi2_wrapper_core.h``, shared with the sampled wrapper) compile with
   ``-std=c99 -Wall -Wextra -Wpedantic -Werror``, so the shipped sources are clean under the flags
   another tool would use, and with ``-O2 -fPIC -ffp-contract=off`` (no fused multiply-add: results reproducible);
3. the FMU is zipped reproducibly (sorted entries, fixed timestamps) with
   ``modelDescription.xml``, ``binaries/linux64/<id>.so``, ``binaries/win64/<id>.dll`` where the
   MinGW-w64 cross compiler is installed (the same sources and flags, :mod:`fmu_plant.platforms`),
   ``sources/`` (every C file and header, so that FMPy's ``compile`` rebuilds it) and
   ``documentation/index.html``.

The build is cached: a content hash of everything an FMU depends on (:func:`source_files`: the C
it ships and every module of the project its build runs, its docstrings included; the versions of
CasADi, NumPy, docutils and Python; the compiler command, version and flags) is stored beside the
FMU; when it matches, the FMU is reused. ``CC`` selects the compiler (default ``cc``,
then ``gcc``, then ``clang``), ``CC_WIN64`` the cross compiler (:mod:`fmu_plant.platforms`).

``modelDescription.xml`` carries the package's version and license (its installed metadata), the
author and a ``generationDateAndTime``: ``SOURCE_DATE_EPOCH`` when set (the reproducible-builds
convention), else the newest modification time of the files the content hash covers, so that the
same sources give the same bytes; the date is part of the content hash, so touching a source
rebuilds the FMU.
"""

from __future__ import annotations

import ctypes
import fcntl
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import fmpy

from . import codegen, fmi3, handwritten, platforms
from .bench_model import bench
from .model import ModelDefinition
from .pid_model import load_pid

PACKAGE_DIR = Path(__file__).parent
CHECKOUT = PACKAGE_DIR.parent
#: The libraries whose output goes into an FMU: CasADi writes the equations' C, NumPy computes the
#: polynomial fit's coefficients (constants of the build), docutils renders the documentation.
LIBRARIES = ("casadi", "numpy", "docutils")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMI_HEADER_DIR = Path(fmpy.__file__).parent / "c-code"
COMMON_FLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=")
WRAPPER_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
#: The zip entries' timestamp (the earliest a zip can hold): same sources, same bytes.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
PLATFORM = "linux64"
DISTRIBUTION = "pneumatic-cosim"
AUTHOR = "the pneumatic-cosim authors"



@dataclass(frozen=True)
class Recipe:
    """What one FMU is built from: its model identifier, the factory of its model (a CasADi
    :class:`~fmu_plant.model.ModelDefinition` or a hand-written
    :class:`~fmu_plant.handwritten.HandWrittenModel`) and the Python modules beyond this package's
    whose code, tables and docstrings make its files (part of its content hash)."""

    model_id: str
    model: Callable[[], ModelDefinition | handwritten.HandWrittenModel]
    python: tuple[Path, ...] = ()

    @property
    def handwritten(self) -> bool:
        return isinstance(self.model(), handwritten.HandWrittenModel)


#: This package's FMUs, the CasADi models: identifier -> recipe.
RECIPES: dict[str, Recipe] = {
    "ElectropneumaticBench": Recipe("ElectropneumaticBench", bench),
    "LoadForcePID": Recipe("LoadForcePID", load_pid),
}


#: Says what is being built, when something is (a cached build says nothing); ``cosim`` shows it.
log = logging.getLogger("fmu_plant.build")


class BuildError(RuntimeError):
    """The FMU build failed (no compiler, a compile error); the message is one line."""


def find_compiler() -> str:
    """The C compiler: ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on ``PATH``."""
    cc = os.environ.get("CC")
    if cc:
        if shutil.which(cc.split()[0]) is None:
            raise BuildError(f"the C compiler CC={cc!r} was not found; install one or unset CC")
        return cc
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise BuildError(
        "no C compiler found (tried $CC, cc, gcc, clang): install gcc (apt-get install gcc) or set CC"
    )


@functools.lru_cache(maxsize=8)
def compiler_version(cc: str) -> str:
    """The first line of ``cc --version`` (run once per process and compiler: every FMU's and C
    library's content hash asks for it)."""
    out = subprocess.run([*cc.split(), "--version"], capture_output=True, text=True, check=False)
    return out.stdout.splitlines()[0] if out.stdout else cc


def _run(cmd: list[str], what: str) -> None:
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        detail = (result.stderr or result.stdout).strip().splitlines()
        first = next((line for line in detail if "error" in line), detail[0] if detail else "")
        raise BuildError(f"compiling {what} failed: {first} (command: {' '.join(cmd)})")


def _documentation_html(model) -> str:
    """The FMU's ``documentation/index.html``. Deferred import: docutils costs about 25 ms
    (``python -X importtime``) and only a build that is not cached needs it, not every run."""
    from . import documentation

    return documentation.documentation_html(model)


def source_files(recipe: Recipe, fmi: int = 2) -> list[Path]:
    """Every file the FMU of ``recipe`` is built from: the C copied into its ``sources/`` (the
    wrapper and the core it includes, the model's C files, the FMI headers) and the source of every
    module of the project that its build runs, whose code, tables and docstrings make its C, ``modelDescription.xml``,
    ``model_config.h`` and ``documentation/index.html``: all of ``fmu_plant`` and the recipe's own
    (for the hand-written models, the ``controller`` package: the law's defaults and docstring, the
    reference). tests/fmu/test_build.py checks this against the modules a build imports and the
    files its ``sources/`` holds. ``fmi=3``: the FMI 3.0 archive's, the FMI 3.0 layer and headers
    added (:mod:`fmu_plant.fmi3`)."""
    python = [*sorted(PACKAGE_DIR.glob("*.py")), *recipe.python]
    model = recipe.model()
    if isinstance(model, handwritten.HandWrittenModel):
        c_files = [handwritten.WRAPPER_SOURCE, codegen.WRAPPER_CORE, *model.sources]
    else:
        c_files = [codegen.WRAPPER_SOURCE, codegen.WRAPPER_CORE, codegen.PORTABLE_MATH]
    headers = [FMI_HEADER_DIR / n for n in FMI_HEADERS]
    if fmi == 3:
        c_files.append(fmi3.WRAPPER_SOURCE)
        headers += [FMI_HEADER_DIR / n for n in fmi3.FMI3_HEADERS]
    return [*python, *c_files, *headers]


def _source_files(recipe: Recipe, fmi: int) -> list[Path]:
    """:func:`source_files` of an FMI 2.0 build called as it was before FMI 3.0, of an FMI 3.0 one with ``fmi``."""
    return source_files(recipe) if fmi == 2 else source_files(recipe, fmi)


@functools.lru_cache(maxsize=1)
def _distribution() -> tuple[str, str]:
    """The installed package's version and license (its metadata parsed once per process)."""
    info = metadata.metadata(DISTRIBUTION)
    return info["Version"], info.get("License-Expression") or info.get("License") or ""


def provenance(recipe: Recipe, fmi: int = 2) -> codegen.Provenance:
    """Version, author, license and generation date of the FMU of ``recipe`` (see the module doc)."""
    version, license = _distribution()
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    seconds = int(epoch) if epoch else max(int(f.stat().st_mtime) for f in _source_files(recipe, fmi))
    date = datetime.fromtimestamp(seconds, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return codegen.Provenance(version=version, author=AUTHOR, license=license, generation_date=date)


def content_hash(recipe: Recipe, cc: str, fmi: int = 2) -> str:
    """SHA-256 of everything the FMU of ``recipe`` depends on: its files (:func:`source_files`, each
    by its path in the checkout), the versions of the libraries whose output goes into it
    (:data:`LIBRARIES`) and of Python, the compiler command, its version and flags, the platform, each
    cross-compiled platform's compiler, version and link flags, and the FMU's provenance (and, for
    ``fmi=3``, the FMI version: an FMI 2.0 archive's hash is what it was before FMI 3.0 came)."""
    h = hashlib.sha256()
    if fmi == 3:
        h.update(b"fmi3\0")
    for f in _source_files(recipe, fmi):
        name = f.relative_to(CHECKOUT).as_posix() if f.is_relative_to(CHECKOUT) else f.name
        h.update(name.encode() + b"\0" + f.read_bytes() + b"\0")
    info = provenance(recipe, fmi)
    missing_cross_compiler = platforms.unavailable()
    if missing_cross_compiler:
        raise BuildError(missing_cross_compiler)
    cross = [f"{p.name} {p.cc} {compiler_version(p.cc)} {platforms.runtime_version(p.cc)} {' '.join(p.link_flags)}"
             for p in platforms.cross()]
    # the date too: a touched source is a rebuild, so that a cached FMU is the bytes a build gives
    for extra in (*(metadata.version(lib) for lib in LIBRARIES), platform.python_version(), cc,
                  compiler_version(cc), " ".join(COMMON_FLAGS + WRAPPER_FLAGS), sys.platform,
                  info.version, info.license, info.generation_date, *cross):
        h.update(extra.encode() + b"\0")
    return h.hexdigest()


def compile_binary(cc: str, sources: Path, target: Path, model_id: str,
                   link_flags: tuple[str, ...] = ("-shared",), fmi: int = 2) -> None:
    """Compile ``sources/`` into the shared library ``target`` (for another platform: its
    compiler ``cc`` and ``link_flags``, :mod:`fmu_plant.platforms`); ``fmi=3``: the FMI 3.0 layer
    as the wrapper (it includes the FMI 2.0 one)."""
    wrapper = (fmi3.WRAPPER_SOURCE if fmi == 3 else codegen.WRAPPER_SOURCE).name
    obj_dir = sources.parent / "obj" / target.parent.name
    obj_dir.mkdir(parents=True, exist_ok=True)
    eq_o, wrap_o = obj_dir / "equations.o", obj_dir / "wrapper.o"
    cc_cmd = cc.split()
    _run([*cc_cmd, *COMMON_FLAGS, *WRAPPER_FLAGS, "-c", str(sources / f"{model_id}_equations.c"), "-o", str(eq_o)],
         f"the equations of {model_id}")
    _run([*cc_cmd, *COMMON_FLAGS, *WRAPPER_FLAGS, "-I", str(sources), "-c",
          str(sources / wrapper), "-o", str(wrap_o)], f"the FMI wrapper of {model_id}")
    target.parent.mkdir(parents=True, exist_ok=True)
    _run([*cc_cmd, *link_flags, "-o", str(target), str(wrap_o), str(eq_o), "-lm"], f"the library of {model_id}")
    _check_binary(target, model_id, fmi)


#: The function whose export says a library offers the API of each FMI version.
INSTANTIATE = {2: "fmi2Instantiate", 3: "fmi3InstantiateCoSimulation"}


def _check_binary(target: Path, model_id: str, fmi: int = 2) -> None:
    """Refuse a library that does not export the FMI 2.0 (3.0) API (a DLL: or that needs non-system DLLs)."""
    if target.suffix == ".dll":
        problem = platforms.check_dll(target, INSTANTIATE[fmi])
        if problem:
            raise BuildError(f"the win64 library of {model_id} would not load in a Windows tool: {problem}")
        return
    try:
        getattr(ctypes.CDLL(str(target.resolve())), INSTANTIATE[fmi])
    except (OSError, AttributeError) as e:
        raise BuildError(f"the library of {model_id} does not export the FMI {fmi}.0 API: {e}") from e


def write_zip(fmu: Path, root: Path) -> None:
    """Zip the folder ``root`` into ``fmu`` with sorted entries and fixed timestamps."""
    tmp = fmu.with_name(f".{fmu.name}.{os.getpid()}.tmp")
    files = sorted(p for p in root.rglob("*") if p.is_file())
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, path.read_bytes())
    tmp.replace(fmu)


def build_fmu(recipe: Recipe, out_dir: Path, force: bool = False, fmi: int = 2) -> Path:
    """Build (or reuse from the cache) the FMU of ``recipe`` in ``out_dir``, FMI 2.0 or, with
    ``fmi=3``, FMI 3.0 (:mod:`fmu_plant.fmi3`).

    Safe when several processes build into the same folder: a lock file serialises them, each
    build works in a private temporary folder, and the FMU replaces the old one atomically.
    """
    cc = find_compiler()
    model_id = recipe.model_id
    fmu = out_dir / f"{model_id}.fmu"
    stamp = out_dir / f"{model_id}.fmu.sha256"
    version = {} if fmi == 2 else {"fmi": fmi}  # an FMI 2.0 build's calls as they were
    digest = content_hash(recipe, cc, **version)

    def cached() -> bool:
        return not force and fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == digest

    if cached():
        return fmu
    with open(out_dir / f".{model_id}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if cached():  # another process built it while this one waited
            return fmu
        log.info("building %s.fmu%s into %s (%s)", model_id, "" if fmi == 2 else f" (FMI {fmi}.0)", out_dir,
                 "forced: the cache is not used" if force else "once: it is cached")
        platforms.say_how_to_add_win64()
        work = Path(tempfile.mkdtemp(prefix=f".{model_id}-", dir=out_dir))
        try:
            _build_in(recipe, cc, work, fmu, **version)
            stamp.write_text(digest + "\n")
            kept = out_dir / model_id  # the unzipped tree, kept for inspection
            shutil.rmtree(kept, ignore_errors=True)
            work.rename(kept)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return fmu


def _build_handwritten_in(recipe: Recipe, cc: str, root: Path, fmi: int = 2) -> handwritten.HandWrittenModel:
    """Generate and compile the hand-written model of ``recipe`` into the FMU tree ``root``."""
    sources = root / "sources"
    model_id = recipe.model_id
    model = recipe.model()
    if fmi == 3:
        fmi3.generate(model, sources, provenance(recipe, fmi))
    else:
        handwritten.generate(model, sources, provenance(recipe))
    wrapper = (fmi3.WRAPPER_SOURCE if fmi == 3 else handwritten.WRAPPER_SOURCE).name
    for name in (*FMI_HEADERS, *(fmi3.FMI3_HEADERS if fmi == 3 else ())):
        shutil.copy(FMI_HEADER_DIR / name, sources / name)
    for target_platform in (platforms.native(cc), *platforms.cross()):
        target = target_platform.binary(root, model_id, fmi)
        target.parent.mkdir(parents=True)
        _run([*target_platform.cc.split(), *COMMON_FLAGS, *WRAPPER_FLAGS, *target_platform.link_flags, "-I",
              str(sources), "-o", str(target), str(sources / wrapper), "-lm"],
             f"the FMU {model_id} ({target_platform.name})")
        if target.suffix == ".dll" or fmi == 3:
            _check_binary(target, model_id, fmi)
    return model


def _build_in(recipe: Recipe, cc: str, work: Path, fmu: Path, fmi: int = 2) -> None:
    """Generate, compile and zip the FMU of ``recipe`` in the folder ``work``."""
    root = work / "fmu"
    sources = root / "sources"
    model_id = recipe.model_id

    def page(model) -> str:
        html = _documentation_html(model)
        return fmi3.documentation(html) if fmi == 3 else html

    if recipe.handwritten:
        model = _build_handwritten_in(recipe, cc, root, fmi)
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(page(model))
        write_zip(fmu, root)
        return
    model = recipe.model()
    if fmi == 3:
        fmi3.generate(model, sources, provenance(recipe, fmi))
    else:
        codegen.generate(model, sources, provenance(recipe))
        for wrapper in (codegen.WRAPPER_SOURCE, codegen.WRAPPER_CORE, codegen.PORTABLE_MATH):
            shutil.copy(wrapper, sources / wrapper.name)
    for name in (*FMI_HEADERS, *(fmi3.FMI3_HEADERS if fmi == 3 else ())):
        shutil.copy(FMI_HEADER_DIR / name, sources / name)
    compile_binary(cc, sources, platforms.native(cc).binary(root, model_id, fmi), model_id, fmi=fmi)
    for cross in platforms.cross():
        compile_binary(cross.cc, sources, cross.binary(root, model_id, fmi), model_id, cross.link_flags, fmi)
    (root / "documentation").mkdir()
    (root / "documentation" / "index.html").write_text(page(model))
    shutil.rmtree(sources.parent / "obj", ignore_errors=True)
    write_zip(fmu, root)


def build_root() -> Path:
    """Where builds go: ``build/`` of the source checkout this package runs from, or, for an
    installed (non-editable) package, ``$XDG_CACHE_HOME/pneumatic-cosim`` (``~/.cache/...``)."""
    checkout = PACKAGE_DIR.parent
    if (checkout / "pyproject.toml").exists():
        return checkout / "build"
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return cache / "pneumatic-cosim"


def build_fmus(recipes: dict[str, Recipe], out_dir: str | Path | None = None, force: bool = False,
               fmi: int = 2) -> dict[str, Path]:
    """Build the FMUs of ``recipes`` into ``out_dir`` (default: ``fmus/`` under :func:`build_root`,
    whatever the current directory); ``fmi=3``: their FMI 3.0 twins, into its ``fmi3/`` folder.

    Returns ``{model_identifier: path}``. Reuses an FMU whose content hash is unchanged unless
    ``force``. Raises :class:`BuildError` (one-line message) when no C compiler is found or a
    compilation fails.
    """
    if fmi not in (2, 3):
        raise BuildError(f"FMI {fmi}: the FMUs are built as FMI 2.0 or 3.0")
    out = Path(out_dir) if out_dir is not None else build_root() / "fmus"
    if fmi == 3:
        out = out / fmi3.SUBFOLDER
    out.mkdir(parents=True, exist_ok=True)
    return {model_id: build_fmu(recipe, out, force, fmi) for model_id, recipe in recipes.items()}


#: Flags of the project's small hand-written C libraries (the stepping kernel, the compiled
#: controller): the wrapper's strict warnings, no fused multiply-add (so results equal the Python
#: code's bit for bit), and every function visible (the FMUs' ``-fvisibility=hidden`` is not wanted).
NATIVE_FLAGS = (*WRAPPER_FLAGS, "-O2", "-fPIC", "-ffp-contract=off", "-shared")


#: The headers a small library may include (``-I`` this folder): the portable functions and the
#: sensor noise (:mod:`fmu_plant.portable`), shared with the FMUs.
NATIVE_INCLUDE = PACKAGE_DIR / "c"


def native_library(source: Path, what: str) -> Path:
    """Compile the C file ``source`` into a shared library (once, cached by the hash of the source,
    of the headers of :data:`NATIVE_INCLUDE`, the flags and the compiler, under ``native/`` of
    :func:`build_root`, safe for concurrent processes) and return its path. Raises
    :class:`BuildError` with a one-line message."""
    cc = find_compiler()
    headers = b"".join(h.name.encode() + b"\0" + h.read_bytes() for h in sorted(NATIVE_INCLUDE.glob("*.h")))
    digest = hashlib.sha256(source.read_bytes() + headers + " ".join(NATIVE_FLAGS).encode()
                            + compiler_version(cc).encode())
    folder = build_root() / "native" / f"{source.stem}-{digest.hexdigest()[:16]}"
    target = folder / f"lib{source.stem}.so"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not target.exists():
            log.info("compiling %s into %s (once: it is cached)", what, folder)
            tmp = folder / f".lib{source.stem}.{os.getpid()}.so"
            _run([*cc.split(), *NATIVE_FLAGS, "-I", str(NATIVE_INCLUDE), "-o", str(tmp), str(source), "-lm"], what)
            os.replace(tmp, target)
    return target
