#!/usr/bin/env bash
# Builds procbake and runs every test (CTest: engine, job spec, service, POV-Ray, e2e).
# On a fresh Debian 12 machine it installs the packages it needs (root or sudo).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
"$root/scripts/build.sh" all
cd "$build"
ctest --output-on-failure -j1 --timeout 900 "$@"
