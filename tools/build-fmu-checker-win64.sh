#!/bin/sh
# Cross-build the FMU Compliance Checker for win64 with MinGW-w64, to run under Wine on the FMUs'
# binaries/win64 (tests/fmu/test_platforms.py runs it where FMU_COMPLIANCE_CHECKER_WIN64 names it).
#
# Usage: tools/build-fmu-checker-win64.sh CHECKER_SOURCES FMIL_SOURCES OUT_DIR
#   CHECKER_SOURCES  a clone of github.com/modelica-tools/FMUComplianceChecker
#   FMIL_SOURCES     a clone of github.com/modelon-community/fmi-library (its tag 2.0.3 is used)
#   OUT_DIR          receives fmuCheck.win64.exe
# Needs x86_64-w64-mingw32-gcc, git, make and a CMake older than 4 (fmi-library 2.0.3 reads the
# LOCATION property CMake 4 refuses): Debian's /usr/bin/cmake (3.25) is used when present.
# Nothing is fetched: the checker's CMake clones fmi-library from FMIL_SOURCES. The changes, made in
# copies under a temporary folder, only make the build cross-compile:
#   * the toolchain file passed down to fmi-library and to its Expat;
#   * C only (fmi-library's tests, the one C++ part, are not built; MinGW's C++ is not needed);
#   * <Shlwapi.h> and Shlwapi spelt as MinGW-w64 installs them (shlwapi: Linux names are case-sensitive).
set -eu
[ $# -eq 3 ] || { echo "usage: $0 CHECKER_SOURCES FMIL_SOURCES OUT_DIR" >&2; exit 2; }
CMAKE=cmake
[ -x /usr/bin/cmake ] && CMAKE=/usr/bin/cmake
OUT=$(mkdir -p "$3" && cd "$3" && pwd)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

git clone -q "$2" "$WORK/fmil"
(
    cd "$WORK/fmil"
    git checkout -q -b win64 2.0.3
    sed -i 's#^\(\t\t-DCMAKE_INSTALL_PREFIX:PATH=${CMAKE_BINARY_DIR}/ExpatEx/install\)$#\1\n\t\t-DCMAKE_TOOLCHAIN_FILE:FILEPATH=${CMAKE_TOOLCHAIN_FILE}#' \
        Config.cmake/fmixml.cmake
    sed -i 's/^project (FMILibrary)/project (FMILibrary C)/' CMakeLists.txt
    sed -i 's/^project(expat)/project(expat C)/' ThirdParty/Expat/expat-2.1.0/CMakeLists.txt
    git -c user.name=build -c user.email=build@localhost commit -qam "cross-compile for win64"
)
git clone -q "$1" "$WORK/checker"
(
    cd "$WORK/checker"
    # (its CMakeLists.txt has CRLF line ends: no pattern ends with $)
    sed -i -e "s#GIT_REPOSITORY \"https://github.com/modelon-community/fmi-library.git\"#GIT_REPOSITORY \"$WORK/fmil\"#" \
        -e 's#GIT_TAG 2.0.3#GIT_TAG win64#' \
        -e 's#^\(\t-DFMILIB_FMI_PLATFORM:STRING=${FMUCHK_FMI_PLATFORM}\)#\1\n\t-DCMAKE_TOOLCHAIN_FILE:FILEPATH=${CMAKE_TOOLCHAIN_FILE}#' \
        -e 's/-DFMILIB_BUILD_TESTS:BOOLEAN=ON/-DFMILIB_BUILD_TESTS:BOOLEAN=OFF/' \
        -e 's/^project (FMIComplianceChecker)/project (FMIComplianceChecker C)/' \
        -e 's/target_link_libraries(${fmuCheck} Shlwapi)/target_link_libraries(${fmuCheck} shlwapi)/' CMakeLists.txt
    sed -i 's/#include <Shlwapi.h>/#include <shlwapi.h>/' src/Common/fmuChecker.c
)
for patched in "$WORK/fmil/Config.cmake/fmixml.cmake" "$WORK/checker/CMakeLists.txt"; do
    grep -q CMAKE_TOOLCHAIN_FILE "$patched" || { echo "$0: $patched did not take the change (another version?)" >&2; exit 1; }
done
grep -q "GIT_REPOSITORY \"$WORK/fmil\"" "$WORK/checker/CMakeLists.txt" ||
    { echo "$0: the checker's CMakeLists.txt does not fetch fmi-library as expected (another version?)" >&2; exit 1; }
cat > "$WORK/mingw.cmake" <<'EOF'
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR x86_64)
set(CMAKE_C_COMPILER x86_64-w64-mingw32-gcc)
set(CMAKE_RC_COMPILER x86_64-w64-mingw32-windres)
set(CMAKE_FIND_ROOT_PATH /usr/x86_64-w64-mingw32)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
EOF
mkdir "$WORK/build"
cd "$WORK/build"
# the CMake of the external projects is found on PATH
PATH=$(dirname "$(command -v "$CMAKE")"):$PATH
"$CMAKE" -DCMAKE_TOOLCHAIN_FILE="$WORK/mingw.cmake" -DFMUCHK_FMI_PLATFORM=win64 -DFMUCHK_BUILD_WITH_STATIC_RTLIB=ON \
    -DFMUCHK_INSTALL_PREFIX="$WORK/install" "$WORK/checker" >"$WORK/configure.log" 2>&1 ||
    { tail -20 "$WORK/configure.log" >&2; exit 1; }
make install >"$WORK/make.log" 2>&1 || { tail -20 "$WORK/make.log" >&2; exit 1; }
cp "$WORK/install/fmuCheck.win64.exe" "$OUT/"
echo "$OUT/fmuCheck.win64.exe"
