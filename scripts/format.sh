#!/usr/bin/env bash
# Formats every tracked C++ file with the checked-in .clang-format (Debian's clang-format 14),
# or with --check lists the files that differ from it and exits 1.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
command -v clang-format >/dev/null || { echo "format: clang-format is missing (scripts/deps.sh installs it)" >&2; exit 1; }
mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.cc' '*.hpp')
if [ "${1:-}" = --check ]; then
  bad=0
  for f in "${files[@]}"; do
    if ! clang-format --style=file "$f" | cmp -s - "$f"; then
      echo "format: $f differs from .clang-format (run scripts/format.sh)"
      bad=$((bad + 1))
    fi
  done
  echo "format: ${#files[@]} files checked, $bad unformatted"
  [ "$bad" -eq 0 ]
else
  clang-format --style=file -i "${files[@]}"
fi
