#!/bin/sh
# Build fmusim, the Reference FMUs' FMI 1.0/2.0/3.0 simulator, from its sources of release v0.0.38
# (the last with fmusim in the Reference FMUs' repository), against the system's libraries: an
# independent FMI 3.0 importer and model-description checker (libxml2 validates modelDescription.xml
# against its FMI 3.0 schema, then it checks the variables and the ModelStructure).
# tests/fmu/test_fmi3.py runs it on the four FMI 3.0 archives where $FMUSIM or `fmusim` on PATH names it.
#
# Usage: tools/build-fmusim.sh REFERENCE_FMUS_SOURCES OUT_DIR
#   REFERENCE_FMUS_SOURCES  a clone of github.com/modelica/Reference-FMUs (its tag v0.0.38 is used)
#   OUT_DIR                 receives fmusim
# Needs gcc and Debian's libxml2-dev, libminizip-dev and libsundials-dev (CVODE 6.4: the sources ask
# for 7.1, whose one difference they use, SUNContext_Create's first argument, is SUN_COMM_NULL =
# NULL here). Nothing is fetched; the upstream build's downloads of zlib, libxml2 and CVODE are
# replaced by those packages.
set -eu
[ $# -eq 2 ] || { echo "usage: $0 REFERENCE_FMUS_SOURCES OUT_DIR" >&2; exit 2; }
OUT=$(mkdir -p "$2" && cd "$2" && pwd)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
git -C "$1" archive v0.0.38 fmusim src include | tar -x -C "$WORK"
cd "$WORK"
gcc -O2 -DFMUSIM_VERSION='"0.0.38"' -DSUN_COMM_NULL=NULL -I include -I fmusim -I /usr/include/minizip \
    -I /usr/include/libxml2 src/FMI.c src/FMI1.c src/FMI2.c src/FMI3.c src/structured_variable_name.yy.c \
    src/structured_variable_name.tab.c fmusim/*.c -o "$OUT/fmusim" \
    -lxml2 -lminizip -lz -lsundials_cvode -lsundials_nvecserial -lm -ldl 2>"$WORK/warnings" \
    || { cat "$WORK/warnings" >&2; exit 1; }
echo "$OUT/fmusim"
