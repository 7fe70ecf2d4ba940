#!/usr/bin/env bash
# Installs the Debian 12 packages procbake needs, only those missing.
# Usage: scripts/deps.sh [build|test|all]   (root, or a user with sudo)
set -euo pipefail
what=${1:-all}
pkgs=(cmake g++ make pkg-config python3
      libopenimageio-dev openimageio-tools libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev
      nlohmann-json3-dev libspdlog-dev catch2 libsqlite3-dev sqlite3 libhwy-dev)
if [ "$what" != build ]; then
  pkgs+=(povray bubblewrap curl libnoise-dev)
  # The format check (scripts/format.sh --check, CTest `format`): Debian's clang-format 14.
  pkgs+=(clang-format)
  # The profile in docs/performance.md (bench/profile.py, run by scripts/performance.sh).
  pkgs+=(linux-perf)
  # Client tests (issue 7): the add-on in Blender (numpy for its image checks), the page in
  # Chromium (playwright-core from npm: scripts/clients_node.sh), nginx in front of procbaked.
  pkgs+=(blender python3-numpy chromium nginx)
  # Cluster tests (issue 8): a single-node Slurm on this machine (scripts/slurm/start-local.sh).
  pkgs+=(slurm-wlm munge)
  # Container test (issue 16): Debian's dockerd and debootstrap for a local debian:12 base image.
  pkgs+=(docker.io debootstrap)
  # Node.js may come from elsewhere (NodeSource bundles npm, and Debian's npm conflicts with it).
  command -v node >/dev/null || pkgs+=(nodejs)
  command -v npm >/dev/null || pkgs+=(npm)
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then exit 0; fi
echo "deps: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
