#!/usr/bin/env bash
# Installs what is needed, builds everything with warnings as errors, and runs the whole
# test suite under ctest. This is README command (2) and what CI runs (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
build=${T2H_BUILD_DIR:-build/tests}
jobs=$(nproc)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DT2H_WERROR=ON -DT2H_BUILD_TESTS=ON -DT2H_BUILD_EXAMPLES=ON
cmake --build "$build" -j "$jobs"
ctest --test-dir "$build" --output-on-failure -j "$jobs"

# The same suite built with clang under AddressSanitizer + UndefinedBehaviorSanitizer,
# warnings as errors: the second supported compiler stays clean and no test touches
# memory it should not. Tests labelled "slow" (full-length generations) run only above.
clang_build=${build}-clang-sanitize
CC=clang CXX=clang++ cmake -S . -B "$clang_build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DT2H_WERROR=ON -DT2H_SANITIZE=ON \
  -DT2H_BUILD_TESTS=ON -DT2H_BUILD_EXAMPLES=ON -DT2H_BUILD_FUZZERS=ON
cmake --build "$clang_build" -j "$jobs"

# Each fuzz target for a bounded time from a copy of its seed corpus; any crash fails.
fuzz_seconds=${T2H_FUZZ_SECONDS:-30}
for target in weights mesh tokenizer; do
  corpus=$(mktemp -d)
  cp tests/fuzz/corpus/"$target"/* "$corpus"/
  log="$clang_build/fuzz_$target.log"
  if ! "$clang_build/tests/fuzz/fuzz_$target" -max_total_time="$fuzz_seconds" -print_final_stats=1 "$corpus" >"$log" 2>&1; then
    tail -40 "$log"
    echo "fuzz_$target found a crash (log: $log)"
    exit 1
  fi
  rm -rf "$corpus"
  echo "fuzz_$target: $(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}') inputs in ${fuzz_seconds}s, no crash"
done

ctest --test-dir "$clang_build" --output-on-failure -j "$jobs" -LE slow
