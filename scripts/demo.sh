#!/usr/bin/env bash
# The main job on the embedded default: builds procbake (installing missing Debian
# packages), starts procbaked on 127.0.0.1 with SQLite and a local data folder, submits
# the bundled sample, waits, fetches every artifact, renders the emitted POV-Ray scene
# with a plain `povray` and prints how it compares with the bake.
#   scripts/demo.sh [OUT_DIR]      (default: out/demo)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${PROCBAKE_BUILD:-$root/build}
out=$(mkdir -p "${1:-$root/out/demo}" && cd "${1:-$root/out/demo}" && pwd)
"$root/scripts/build.sh" all

bin="$build/clients/cli/procbake"
daemon="$build/server/procbaked"
data="$out/data"
arts="$out/artifacts"
rm -rf "$arts"
mkdir -p "$data"
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
url="http://127.0.0.1:$port"

"$daemon" --listen "127.0.0.1:$port" --data "$data" --insecure-no-auth >"$out/procbaked.log" 2>&1 &
pid=$!
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  curl -fsS "$url/healthz" >/dev/null 2>&1 && break
  sleep 0.1
done
echo "procbaked listening on $url (data: $data, log: $out/procbaked.log)"

"$bin" submit "$root/scripts/sample/job.json" --server "$url" --wait --out "$arts"
echo "artifacts: $arts"
ls -1 "$arts" | sed 's/^/  /'

python3 - "$arts/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
v = r.get("verify", {})
wins = v.get("windows", [])
print(f"daemon's sandboxed POV-Ray check: {v.get('status', 'not run')}: max {v.get('max_lsb16')} LSB16, "
      f"RMSE {v.get('rmse_lsb16', 0):.4g} LSB16 over {v.get('values', 0)} values in {len(wins)} windows "
      f"(tolerance {v.get('tolerance_max_lsb16')} LSB16, a constant)")
for w in wins:
    print(f"  window {w.get('role')} x {w.get('x0')}..{w.get('x1')} y {w.get('y0')}..{w.get('y1')}: "
          f"max {w.get('diff', {}).get('max_lsb16')} LSB16")
PY
echo "independent POV-Ray check: rendering pov/verify.pov with a plain povray"
( cd "$arts/pov" && LC_ALL=C povray verify.ini >"$out/povray.log" 2>&1 )
"$bin" compare "$arts/pov/verify.png" "$arts/pov/reference.png" --tolerance 1
