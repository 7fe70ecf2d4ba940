#!/usr/bin/env bash
# Configures and builds procbake into build/ (or $PROCBAKE_BUILD), once; later calls
# rebuild only what changed. Installs missing Debian packages first.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
"$root/scripts/deps.sh" "${1:-all}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
fi
cmake --build "$build" -j"$(nproc)"
