#!/bin/sh
# Install what ecospy needs at run time and pip cannot give it (idempotent, non-interactive):
#   1. Debian's libtbb12 (ecospy's libecosc.so links libtbb.so.12), only when it is missing;
#   2. the exec bit on ecospy's bundled `ecos` and `proxyfmu` executables in site-packages.
# Usage: tools/install-system-deps.sh   (as root for step 1; PYTHON selects the interpreter)
set -eu
PYTHON=${PYTHON:-python3}

if ! /sbin/ldconfig -p 2>/dev/null | grep -q 'libtbb\.so\.12'; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "install-system-deps: libtbb12 is missing and installing it needs root (apt-get install libtbb12)" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    if ! apt-get install -y --no-install-recommends libtbb12 >/dev/null 2>&1; then
        apt-get update -q >/dev/null
        apt-get install -y --no-install-recommends libtbb12 >/dev/null
    fi
    echo "install-system-deps: installed libtbb12"
fi

ECOSPY_DIR=$("$PYTHON" -c 'import importlib.util, os; s = importlib.util.find_spec("ecospy"); print(os.path.dirname(s.origin) if s else "")')
if [ -n "$ECOSPY_DIR" ]; then
    find "$ECOSPY_DIR" -type f \( -name ecos -o -name proxyfmu \) ! -perm -u+x -exec chmod +x {} \; -exec echo "install-system-deps: made {} executable" \;
fi
