#!/usr/bin/env bash
# The benchmark of issue #6 in one run (bench/README.md): builds t2h_bench, makes the
# paper-size random model, times the PyTorch reference (weights_tools/bench_reference.py),
# the C++ library (t2h_bench) and t2h_bench compiled with the WebAssembly build's flags
# (wasm/flags.sh) under node, on (a) that model and (b) the default model when it exists,
# and (c) PyTorch and C++ on (a) again with one core taken by a spinning shell loop, all at
# the same thread count; then prints one table (bench/compare.py), the CPU's features named.
#
#   bash scripts/bench.sh [--threads N] [--steps K] [--wasm-steps K] [--quick]
#                         [--default-model FILE] [--out DIR]
#
#   --threads N        torch threads, and the threads asked of the library (default: nproc)
#   --steps K          diffusion steps of the full generation row (default 1000)
#   --wasm-steps K     the same for WASM (default 20: a WASM step costs as much at any K,
#                      and 1000 of them take hours; compare.py then compares per step)
#   --quick            a smoke run: 2 repeats, 10 steps (2 under WASM)
#   --default-model F  model (b) (default models/text2hoi-default.t2h.gguf; skipped if absent)
#   --out DIR          results (default out/bench): DIR/<model>/{pytorch,cpp,wasm}.json,
#                      DIR/table.txt
# Run it on an otherwise idle machine: the numbers are wall-clock medians.
set -euo pipefail
cd "$(dirname "$0")/.."

threads=$(nproc) steps=1000 wasm_steps=20 repeats=5 out=out/bench
default_model=models/text2hoi-default.t2h.gguf
while [ $# -gt 0 ]; do
  case "$1" in
    --threads) threads=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --wasm-steps) wasm_steps=$2; shift 2 ;;
    --quick) repeats=2 steps=10 wasm_steps=2; shift ;;
    --default-model) default_model=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "bench.sh: unknown option $1 (see the top of scripts/bench.sh)" >&2; exit 2 ;;
  esac
done

bash scripts/setup.sh
build=${T2H_BUILD_DIR:-build/bench}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DT2H_BUILD_TESTS=OFF -DT2H_BUILD_EXAMPLES=OFF -DT2H_BUILD_BENCH=ON >/dev/null
cmake --build "$build" -j "$(nproc)" --target t2h_bench

# The WASM column: t2h_bench compiled as the WebAssembly build compiles (its flags and
# its BLAS kernels), run by node.
notes=()
wasm=""
if [ ! -f wasm/flags.sh ]; then
  notes+=("WASM skipped: the WebAssembly build (wasm/flags.sh) is not there")
else
  mkdir -p "$out" build/bench-wasm
  # NODE_PATH: Debian's emcc runs its JavaScript optimiser with Debian's node modules.
  # NODERAWFS: the host's files (the weight file, the JSON, /proc); synchronous instantiation:
  # emscripten 3.1.6 would fetch() the .wasm by path, which node 18+ refuses.
  if (export NODE_PATH=/usr/share/nodejs
      source wasm/flags.sh
      emcc "${wasm_compile_flags[@]}" bench/bench.cpp "${wasm_library_sources[@]}" -o build/bench-wasm/t2h_bench.js \
        -sENVIRONMENT=node -sNODERAWFS=1 -sWASM_ASYNC_COMPILATION=0 -sALLOW_MEMORY_GROWTH=1 -sMAXIMUM_MEMORY=4GB -sEXIT_RUNTIME=1
     ) >"$out/wasm_build.log" 2>&1; then
    wasm=build/bench-wasm/t2h_bench.js
  else
    notes+=("WASM skipped: compiling t2h_bench with emcc failed (see $out/wasm_build.log)")
  fi
fi

# (a) paper-size random weights with the open hand; (b) the default model.
mkdir -p "$out"
paper=$out/paper.t2h.gguf
if [ ! -f "$paper" ]; then
  /usr/bin/python3 weights_tools/open_hand/build_open_hand.py --out "$out/open_hand.t2h.gguf"
  /usr/bin/python3 weights_tools/random_model.py --size paper --hand-file "$out/open_hand.t2h.gguf" -o "$paper"
fi
models=("paper=$paper")
if [ -f "$default_model" ]; then
  models+=("default=$default_model")
else
  notes+=("default model skipped: $default_model does not exist")
fi

folders=()
for entry in "${models[@]}"; do
  label=${entry%%=*} model=${entry#*=}
  dir=$out/$label
  mkdir -p "$dir"
  rm -f "$dir"/*.json
  common=(--repeats "$repeats" --threads "$threads")
  echo "== $label: PyTorch reference"
  /usr/bin/python3 weights_tools/bench_reference.py "$model" "${common[@]}" --steps "$steps" --json "$dir/pytorch.json"
  echo "== $label: C++"
  "$build/bench/t2h_bench" "$model" "${common[@]}" --steps "$steps" --json "$dir/cpp.json"
  if [ -n "$wasm" ]; then
    echo "== $label: WASM (node)"
    node "$wasm" "$model" "${common[@]}" --steps "$wasm_steps" --json "$dir/wasm.json" ||
      notes+=("WASM failed on $label (its output is above)")
  fi
  folders+=("$dir")
done

# The same on the paper model with one core taken by another job (a shell loop spinning for
# the whole run): PyTorch and C++ only, the generation at a few steps (the reference's step
# is an order of magnitude slower so).
busy_steps=$(( steps < 20 ? steps : 20 ))
dir=$out/paper-one-core-busy
mkdir -p "$dir"
rm -f "$dir"/*.json
(while :; do :; done) &
spinner=$!
trap 'kill "$spinner" 2>/dev/null' EXIT
echo "== paper, one core busy: PyTorch reference"
/usr/bin/python3 weights_tools/bench_reference.py "$paper" --repeats "$repeats" --threads "$threads" --steps "$busy_steps" --json "$dir/pytorch.json"
echo "== paper, one core busy: C++"
"$build/bench/t2h_bench" "$paper" --repeats "$repeats" --threads "$threads" --steps "$busy_steps" --json "$dir/cpp.json"
kill "$spinner"
trap - EXIT
folders+=("$dir")

echo
note_args=()
for n in "${notes[@]}"; do note_args+=(--note "$n"); done
/usr/bin/python3 bench/compare.py "${folders[@]}" "${note_args[@]}" | tee "$out/table.txt"
