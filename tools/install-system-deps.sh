#!/bin/sh
# Install what the tests need and pip cannot give (idempotent, non-interactive, quiet: it prints
# only what it installed or changed):
#   1. Debian's libtbb12 (ecospy's libecosc.so links libtbb.so.12), only when it is missing;
#   2. the exec bit on ecospy's bundled `ecos` and `proxyfmu` executables in site-packages;
#   3. Debian's gcc-mingw-w64-x86-64 (the cross compiler that adds binaries/win64 to the FMUs) and
#      wine64 (runs the win64 binaries in tests/fmu/test_platforms.py), only when missing; without
#      root this step only says so: the build then makes linux64 binaries and those tests skip.
# Usage: tools/install-system-deps.sh   (as root for steps 1 and 3; PYTHON selects the interpreter)
set -eu
PYTHON=${PYTHON:-python3}

apt_install() {  # apt-get install the packages "$@", updating the package lists once if needed
    export DEBIAN_FRONTEND=noninteractive
    if ! apt-get install -y --no-install-recommends "$@" >/dev/null 2>&1; then
        apt-get update -q >/dev/null
        apt-get install -y --no-install-recommends "$@" >/dev/null
    fi
    echo "install-system-deps: installed $*"
}

if ! /sbin/ldconfig -p 2>/dev/null | grep -q 'libtbb\.so\.12'; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "install-system-deps: libtbb12 is missing and installing it needs root (apt-get install libtbb12)" >&2
        exit 1
    fi
    apt_install libtbb12
fi

ECOSPY_DIR=$("$PYTHON" -c 'import importlib.util, os; s = importlib.util.find_spec("ecospy"); print(os.path.dirname(s.origin) if s else "")')
if [ -n "$ECOSPY_DIR" ]; then
    find "$ECOSPY_DIR" -type f \( -name ecos -o -name proxyfmu \) ! -perm -u+x -exec chmod +x {} \; -exec echo "install-system-deps: made {} executable" \;
fi

# Debian's wine64 puts its loader in /usr/lib/wine, not on PATH
missing=""
command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || missing="gcc-mingw-w64-x86-64"
if ! [ -x /usr/lib/wine/wine64 ] && ! command -v wine64 >/dev/null 2>&1; then
    missing="$missing wine64"
fi
if [ -n "$missing" ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "install-system-deps: not root, so no win64 FMU binaries nor their tests (apt-get install$(printf ' %s' $missing))" >&2
    else
        # shellcheck disable=SC2086 # one word per package
        apt_install $missing
    fi
fi
