#!/usr/bin/env bash
# Regenerates docs/accuracy.{md,csv,svg}: builds, then runs `procbake bench accuracy`
# (a few minutes on 2 cores; the 16-samples-per-pixel reference bakes dominate).
# Extra arguments go to the bench, e.g. `scripts/accuracy.sh --threads 2`.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
"$root/scripts/build.sh"
"$build/clients/cli/procbake" bench accuracy --out "$root/docs" --sample "$root/scripts/sample/job.json" "$@"
