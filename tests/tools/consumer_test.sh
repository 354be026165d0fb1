#!/usr/bin/env bash
# Installs fullslam from BUILD_DIR into a temporary prefix and builds and runs
# examples/consumer against it with find_package(fullslam): the smallest
# program, a Mapper surviving a false loop closure, a custom factor.
set -euo pipefail
build_dir=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
cmake -S "$source_dir/examples/consumer" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" \
  -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/build" > "$work/build.log"
"$work/build/consumer"
"$work/build/robust_mapper"
"$work/build/range_only"
