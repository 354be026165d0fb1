#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and
# runs each for a bounded time, seeded from tests/data and data/. A crash,
# hang (> 10 s per input) or broken property stops the target and its input
# is saved in tests/fuzz/regressions/<target>/, where ctest replays it.
#   tools/fuzz.sh [SECONDS_PER_TARGET=30]   a time-bounded campaign
#   tools/fuzz.sh --runs N                   N executions per target with a fixed
#                                            seed: deterministic, as CI runs it
# FULLSLAM_FUZZ_BUILD=DIR uses an existing clang build with FULLSLAM_FUZZ=ON
# (CI's sanitizer build is one), else build-fuzz/ is configured here.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=30
limit=()
if [[ ${1:-} == --runs ]]; then
  limit=(-runs="$2" -seed=1)
  seconds="(${2} runs)"
else
  seconds=${1:-30}
  limit=(-max_total_time="$seconds")
fi
build=${FULLSLAM_FUZZ_BUILD:-build-fuzz}
if [[ ! -f $build/CMakeCache.txt ]]; then
  CC=clang CXX=clang++ cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DFULLSLAM_FUZZ=ON -DFULLSLAM_SANITIZERS="address;undefined" \
    -DFULLSLAM_BUILD_BENCHMARKS=OFF -DFULLSLAM_BUILD_EXAMPLES=OFF > /dev/null
fi
targets=(graph_reader_fuzzer toro_reader_fuzzer sensor_log_fuzzer carmen_import_fuzzer cli_options_fuzzer)
cmake --build "$build" --target "${targets[@]}" --parallel "$(nproc)" > "$build/fuzz-build.log"
status=0
for target in "${targets[@]}"; do
  corpus=$(mktemp -d)
  if [[ $target == toro_reader_fuzzer ]]; then
    cp tests/fuzz/toro_seeds/* "$corpus"/
  elif [[ $target == carmen_import_fuzzer ]]; then
    cp tests/fuzz/carmen_seeds/* tests/data/*.carmen "$corpus"/
  elif [[ $target == cli_options_fuzzer ]]; then
    cp tests/fuzz/cli_seeds/* "$corpus"/
  else
    cp tests/data/* data/* "$corpus"/ 2>/dev/null || true
  fi
  mkdir -p "tests/fuzz/regressions/$target"
  log="$build/$target.log"
  if "$build/tests/fuzz/$target" "$corpus" "${limit[@]}" -timeout=10 \
      -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1 \
      -artifact_prefix="tests/fuzz/regressions/$target/" > "$log" 2>&1; then
    result=ok
  else
    result="FAILED (input saved under tests/fuzz/regressions/$target/)"
    status=1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo ?)
  echo "fuzz: $target: $runs executions, limit $seconds: $result"
  rm -rf "$corpus"
done
exit $status
