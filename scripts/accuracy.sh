#!/usr/bin/env bash
# Regenerates docs/accuracy.{md,csv,svg}: builds, then runs `procbake bench accuracy`
# (1 Mpx rows and one 4 Mpx pair, 7 interleaved rounds, CPU time with 1 bake thread pinned to one CPU:
# about 5-10 minutes on 2 shared cores; the 32-texels-per-unit tiles dominate).
# Extra arguments go to the bench, e.g. `scripts/accuracy.sh --threads 2`.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
"$root/scripts/build.sh"
"$build/clients/cli/procbake" bench accuracy --out "$root/docs" --sample "$root/scripts/sample/job.json" "$@"
