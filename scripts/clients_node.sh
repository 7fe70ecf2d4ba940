#!/usr/bin/env bash
# Installs the npm packages of the browser test (tests/clients/package.json, pinned by its
# package-lock.json) into tests/clients/node_modules, only when missing.
set -euo pipefail
dir=$(cd "$(dirname "$0")/../tests/clients" && pwd)
if [ -f "$dir/node_modules/playwright-core/package.json" ]; then exit 0; fi
command -v npm >/dev/null || { echo "clients_node: npm is not installed" >&2; exit 1; }
npm ci --prefix "$dir" --no-audit --no-fund --silent
