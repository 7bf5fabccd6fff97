#!/usr/bin/env bash
# Builds the WebAssembly module of the npm package: wasm/dist/text2hoi.mjs (ES module
# factory) + wasm/dist/text2hoi.wasm, from wasm/src/bindings.cpp and the headers, with
# Debian's emscripten (scripts/setup.sh installs it). Does nothing when the outputs are
# newer than every input; --force rebuilds. See wasm/README.md for the flags' reasons.
set -euo pipefail
cd "$(dirname "$0")/.."

out=wasm/dist
mkdir -p "$out"
if [ "${1:-}" != "--force" ] && [ -f "$out/text2hoi.wasm" ] && [ -f "$out/text2hoi.mjs" ] &&
  [ -z "$(find include wasm/src wasm/build.sh wasm/flags.sh -newer "$out/text2hoi.wasm" -type f | head -1)" ]; then
  echo "wasm: $out/text2hoi.wasm is up to date"
  exit 0
fi

# Debian's emcc runs its JavaScript optimiser with Debian's node modules (acorn, terser).
export NODE_PATH=/usr/share/nodejs
source wasm/flags.sh
flags=(
  "${wasm_compile_flags[@]}"
  -lembind
  -sMODULARIZE=1 -sEXPORT_ES6=1 -sEXPORT_NAME=createText2HOI
  -sENVIRONMENT=web,worker      # node loads it too: wasm/index.js hands it the .wasm bytes
  -sFILESYSTEM=0                # every input arrives as bytes
  -sALLOW_MEMORY_GROWTH=1 -sINITIAL_MEMORY=64MB -sMAXIMUM_MEMORY=2GB
)
emcc "${flags[@]}" wasm/src/bindings.cpp "${wasm_library_sources[@]}" -o "$out/text2hoi.mjs"
echo "wasm: wrote $out/text2hoi.mjs and $out/text2hoi.wasm ($(stat -c %s "$out/text2hoi.wasm") bytes)"
