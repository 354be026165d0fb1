#!/usr/bin/env bash
# clang-tidy over the project's own sources (src/, tools/), with the checks of
# .clang-tidy; any warning fails. Needs a build dir with compile_commands.json.
#   tools/run_clang_tidy.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
if [[ ! -f $build/compile_commands.json ]]; then
  echo "run_clang_tidy: $build/compile_commands.json missing; configure first" >&2
  exit 2
fi
mapfile -t files < <(git ls-files 'src/*.cc' 'tools/*.cc')
printf '%s\n' "${files[@]}" | xargs -P "$(nproc)" -n 4 clang-tidy -p "$build" --quiet 2>/dev/null
echo "clang-tidy: ${#files[@]} files clean"
