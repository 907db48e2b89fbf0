"""The platforms the FMUs carry binaries for: ``linux64`` always, ``win64`` where MinGW-w64 is installed.

FMI 2.0 (§2.1: ``binaries/<platform>/<modelIdentifier>.<suffix>``) names the folder and the
file of each platform; the FMI tools most engineers drop an FMU into (Dymola, Simulink,
SimulationX, Amesim, 20-sim, Twin Builder) run on Windows and look for ``binaries/win64``.
Each binary compiles the same generated ``sources/`` with the same flags
(:data:`fmu_plant.build.COMMON_FLAGS` and ``WRAPPER_FLAGS``: ``-O2 -ffp-contract=off`` and
the strict warnings); only the compiler and the link step differ (:class:`Platform`). The
portable functions (docs/model.md §5.1) make the two binaries compute the same bits:
tests/fmu/test_platforms.py runs both through one C driver, the DLL under Wine, and compares their
outputs bit for bit.

``win64`` is cross-compiled by MinGW-w64 (Debian's ``gcc-mingw-w64-x86-64``, the command
``x86_64-w64-mingw32-gcc``): ``$CC_WIN64`` selects another cross compiler, ``CC_WIN64=`` (empty)
builds ``linux64`` only. The DLL is linked with the compiler's runtime static (``-static
-static-libgcc``), so that it imports only DLLs every Windows has (:data:`SYSTEM_DLLS`: KERNEL32
and the C runtime msvcrt, or the UCRT), stripped (``-s``: MinGW's runtime objects carry debug
information), without the link time in its header (``--no-insert-timestamp``) and at the
linker's default image base (its automatic one hashes the output's full path; Windows relocates a
DLL anyway), so that the same sources give the same bytes wherever they are built.
:func:`check_dll` reads its export and import tables (a small reader of the PE format,
:func:`pe_tables`), and the build refuses a DLL that does not export the FMI 2.0 API or needs a
DLL Windows does not have. This module imports nothing of the project: the build calls it.
"""

from __future__ import annotations

import logging
import os
import shutil
import struct
import subprocess
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

#: The MinGW-w64 cross compiler to Windows x86-64 and the Debian package that installs it.
MINGW_CC = "x86_64-w64-mingw32-gcc"
MINGW_PACKAGE = "gcc-mingw-w64-x86-64"
#: DLLs of every Windows installation (lower case); ``api-ms-win-crt-*`` are the UCRT's.
SYSTEM_DLLS = frozenset({"kernel32.dll", "msvcrt.dll", "ucrtbase.dll"})
SYSTEM_DLL_PREFIX = "api-ms-win-crt-"

log = logging.getLogger("fmu_plant.build")


@dataclass(frozen=True)
class Platform:
    """One ``binaries/<name>/`` folder: the compiler that targets it and how a shared library links."""

    name: str
    suffix: str
    cc: str
    link_flags: tuple[str, ...]

    def binary(self, root: Path, model_id: str, fmi: int = 2) -> Path:
        """The FMU's binary for this platform under the FMU tree ``root`` (FMI 3.0: in the folder
        of its platform tuple, :data:`FMI3_FOLDERS`)."""
        folder = FMI3_FOLDERS[self.name] if fmi == 3 else self.name
        return root / "binaries" / folder / f"{model_id}{self.suffix}"


#: FMI 3.0 names a binary's folder by its platform tuple (FMI 3.0 §2.5.1.1), FMI 2.0 by a short name.
FMI3_FOLDERS = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}


def native(cc: str) -> Platform:
    """The platform of the build machine, ``linux64``, compiled by ``cc``."""
    return Platform("linux64", ".so", cc, ("-shared",))


#: Link options of the win64 DLL (see the module's docstring).
WIN64_LINK_FLAGS = ("-shared", "-static", "-static-libgcc", "-s", "-Wl,--no-insert-timestamp",
                    "-Wl,--disable-auto-image-base")


def cross_compiler() -> str | None:
    """The win64 cross compiler: ``$CC_WIN64`` if set (empty: none; :func:`unavailable` says whether
    it is there), else :data:`MINGW_CC` if on ``PATH``."""
    cc = os.environ.get("CC_WIN64")
    if cc is None:
        return MINGW_CC if shutil.which(MINGW_CC) else None
    return cc if cc.strip() else None


def unavailable() -> str | None:
    """Why the cross compiler ``$CC_WIN64`` asks for cannot be run (one line), or None."""
    cc = cross_compiler()
    if cc and shutil.which(cc.split()[0]) is None:
        return f"the win64 cross compiler CC_WIN64={cc!r} was not found; install it or unset CC_WIN64"
    return None


@lru_cache(maxsize=4)
def runtime_version(cc: str) -> str:
    """The version of MinGW-w64's runtime (``__MINGW64_VERSION_STR``), which the DLL links
    statically: part of the build's cache key beside the compiler's version."""
    out = subprocess.run([*cc.split(), "-E", "-P", "-x", "c", "-"], capture_output=True, text=True, check=False,
                         input="#include <_mingw.h>\n__MINGW64_VERSION_STR\n")
    lines = out.stdout.strip().splitlines()
    version = lines[-1].replace('" "', "").strip('"') if out.returncode == 0 and lines else "unknown"
    return f"mingw-w64 runtime {version}"


def cross() -> tuple[Platform, ...]:
    """The platforms the build cross-compiles for: ``win64`` when :func:`cross_compiler` finds one."""
    cc = cross_compiler()
    return (Platform("win64", ".dll", cc, WIN64_LINK_FLAGS),) if cc else ()


_told: set[str] = set()  # what say_how_to_add_win64 has said in this process


def say_how_to_add_win64() -> None:
    """Log, once per process, that the FMUs are built without ``binaries/win64`` and how to add it
    (not when ``CC_WIN64=`` asked for linux64 only)."""
    if not _told and os.environ.get("CC_WIN64") is None and not cross():
        _told.add("win64")
        log.info("building linux64 binaries only: install MinGW-w64 (apt-get install %s, the command %s) "
                 "to add binaries/win64", MINGW_PACKAGE, MINGW_CC)


# ----------------------------------------------------------------------------------------------
# The PE format's export and import tables (Microsoft's "PE Format" specification)
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PeTables:
    machine: int  # 0x8664: x86-64
    exports: tuple[str, ...]  # names, in the table's (sorted) order
    unnamed_exports: int  # exported by ordinal only
    imports: tuple[str, ...]  # DLL names, as the import directory spells them
    delay_imports: int  # entries of the delay-load import directory


def pe_tables(path: Path) -> PeTables:
    """The export and import tables of the PE32+ file ``path``; ValueError if it is not one."""
    data = Path(path).read_bytes()

    def u16(at: int) -> int:
        return struct.unpack_from("<H", data, at)[0]

    def u32(at: int) -> int:
        return struct.unpack_from("<I", data, at)[0]

    if data[:2] != b"MZ" or data[u32(0x3C):u32(0x3C) + 4] != b"PE\0\0":
        raise ValueError(f"{path} is not a PE file")
    coff = u32(0x3C) + 4
    n_sections, optional_size = u16(coff + 2), u16(coff + 16)
    optional = coff + 20
    if u16(optional) != 0x20B:
        raise ValueError(f"{path} is not a 64-bit (PE32+) image")
    n_dirs = u32(optional + 108)
    directories = [(u32(optional + 112 + 8 * i), u32(optional + 116 + 8 * i)) for i in range(n_dirs)]
    sections = [struct.unpack_from("<IIII", data, optional + optional_size + 40 * i + 8) for i in range(n_sections)]

    def offset(rva: int) -> int:
        for virtual_size, address, raw_size, raw_at in sections:
            if address <= rva < address + max(virtual_size, raw_size):
                return rva - address + raw_at
        raise ValueError(f"{path}: address {rva:#x} is in no section")

    def string(rva: int) -> str:
        at = offset(rva)
        return data[at:data.index(b"\0", at)].decode("ascii")

    exports: list[str] = []
    unnamed = 0
    if n_dirs > 0 and directories[0][0]:
        at = offset(directories[0][0])
        n_functions, n_names, names_rva = u32(at + 20), u32(at + 24), u32(at + 32)
        exports = [string(u32(offset(names_rva) + 4 * i)) for i in range(n_names)]
        unnamed = n_functions - n_names
    imports: list[str] = []
    if n_dirs > 1 and directories[1][0]:
        at = offset(directories[1][0])
        while any(data[at:at + 20]):
            imports.append(string(u32(at + 12)))
            at += 20
    delay = 0
    if n_dirs > 13 and directories[13][0]:
        at = offset(directories[13][0])
        while any(data[at:at + 32]):
            delay += 1
            at += 32
    return PeTables(u16(coff), tuple(exports), unnamed, tuple(imports), delay)


def non_system_dlls(tables: PeTables) -> list[str]:
    """The DLLs ``tables`` imports that are not Windows' own (:data:`SYSTEM_DLLS`)."""
    return [d for d in tables.imports
            if d.lower() not in SYSTEM_DLLS and not d.lower().startswith(SYSTEM_DLL_PREFIX)]


def check_dll(path: Path, instantiate: str = "fmi2Instantiate") -> str | None:
    """Why the win64 FMU binary ``path`` would not load in a Windows FMI tool, or None when it would:
    it must be an x86-64 DLL that exports ``instantiate`` (``fmi3InstantiateCoSimulation`` for an
    FMI 3.0 one) and imports system DLLs only."""
    tables = pe_tables(path)
    if tables.machine != 0x8664:
        return f"it is not an x86-64 image (machine {tables.machine:#x})"
    if instantiate not in tables.exports:
        return f"it does not export {instantiate}"
    others = non_system_dlls(tables) + (["delay-loaded DLLs"] if tables.delay_imports else [])
    if others:
        return f"it needs {', '.join(others)} beside it (link the runtime statically)"
    return None
