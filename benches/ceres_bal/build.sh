#!/bin/sh
# Builds the Ceres BAL harness when Ceres is installed (Debian: libceres-dev); prints the
# binary path. Usage: benches/ceres_bal/build.sh [OUT_DIR]   (default: target/ceres_bal)
set -e
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-$here/../../target/ceres_bal}
if [ ! -f /usr/include/ceres/ceres.h ]; then
  echo "Ceres is not installed (apt-get install libceres-dev); skipping" >&2
  exit 0
fi
mkdir -p "$out"
g++ -O3 -DNDEBUG -std=c++17 -I/usr/include/eigen3 "$here/ceres_bal.cc" -o "$out/ceres_bal" \
  -lceres -lglog -lgflags -lpthread
echo "$out/ceres_bal"
