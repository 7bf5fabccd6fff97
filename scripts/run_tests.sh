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
# This build uses AVX2 + FMA even where the machine has AVX-512, so that both of Eigen's
# kernel families are tested.
clang_build=${build}-clang-sanitize
CC=clang CXX=clang++ cmake -S . -B "$clang_build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DT2H_WERROR=ON -DT2H_SANITIZE=ON \
  -DT2H_AVX512=OFF -DT2H_BUILD_TESTS=ON -DT2H_BUILD_EXAMPLES=ON -DT2H_BUILD_FUZZERS=ON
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

# valgrind memcheck of README command (1)'s generation on the default model (2 respaced
# steps, 24 frames, 2 threads; ~2 min): no invalid access, no use of uninitialised memory,
# no leak. valgrind 3.19 cannot decode AVX-512, so this one program is built with AVX2 + FMA.
valgrind_build=${build}-valgrind
cmake -S . -B "$valgrind_build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DT2H_WERROR=ON -DT2H_AVX512=OFF -DT2H_BUILD_TESTS=OFF \
  -DT2H_BUILD_EXAMPLES=ON -DT2H_BUILD_BENCH=OFF >/dev/null
cmake --build "$valgrind_build" -j "$jobs" --target text2hoi_cli
valgrind --error-exitcode=1 --leak-check=full --show-leak-kinds=definite,indirect,possible \
  --errors-for-leak-kinds=definite,indirect,possible --log-file="$valgrind_build/memcheck.log" \
  "$valgrind_build/examples/text2hoi" generate "Pass the mug from the left hand to the right hand." \
  --weights models/text2hoi-default.t2h.gguf --steps 2 --frames 24 --threads 2 --quiet --force \
  --out "$valgrind_build/memcheck.glb" --json "$valgrind_build/memcheck.json" ||
  { tail -60 "$valgrind_build/memcheck.log"; echo "valgrind memcheck found errors (log: $valgrind_build/memcheck.log)"; exit 1; }
echo "valgrind memcheck: $(grep -E 'ERROR SUMMARY' "$valgrind_build/memcheck.log" | sed 's/^==[0-9]*== //')"

# ThreadSanitizer (clang): the thread pool's own tests and README command (1)'s generation
# on 2 threads (20 respaced steps, every stage: ~25 s): any data race exits non-zero (66).
tsan_build=${build}-tsan
CC=clang CXX=clang++ cmake -S . -B "$tsan_build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DT2H_WERROR=ON -DT2H_TSAN=ON \
  -DT2H_BUILD_TESTS=ON -DT2H_BUILD_EXAMPLES=ON -DT2H_BUILD_BENCH=OFF -DT2H_PARITY_TESTS=OFF >/dev/null
cmake --build "$tsan_build" -j "$jobs" --target test_core text2hoi_cli
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
"$tsan_build/tests/test_core" --minimal
"$tsan_build/examples/text2hoi" generate "Pass the mug from the left hand to the right hand." \
  --weights models/text2hoi-default.t2h.gguf --steps 20 --threads 2 --quiet --force \
  --out "$tsan_build/tsan.glb" --json "$tsan_build/tsan.json"
echo "ThreadSanitizer: no data race in the pool's tests or a 2-thread generation"
