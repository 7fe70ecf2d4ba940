#!/usr/bin/env bash
# Speed and scale (issue 6): builds procbake, then runs every peer benchmark one after the
# other in the same run and writes docs/performance.md (peer, scaling, thread and preview
# tables, and each target met or missed), then bench/profile.py adds "Where the time goes"
# (perf CPU-time profile of the sample job at 2048², direct exact / fast and LUT). Takes
# ~20 minutes on the 2-core machine (--big adds 16384² and 32768² to the scaling table:
# ~10 minutes more, ~5 GiB of disk).
#   scripts/performance.sh [--quick] [--big] [--runs N]   (extra arguments go to bench/peers.py)
#   scripts/performance.sh --profile-only                  (only the profile section)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
"$root/scripts/build.sh" all
if [ "${1:-}" != --profile-only ]; then
  python3 "$root/bench/peers.py" --build "$build" --out "$root/docs/performance.md" "$@"
fi
quick=()
for a in "$@"; do [ "$a" = --quick ] && quick=(--size 256); done
exec python3 "$root/bench/profile.py" --build "$build" --out "$root/docs/performance.md" "${quick[@]}"
