#!/usr/bin/env bash
# Builds the two WebAssembly modules of the npm package, from wasm/src/bindings.cpp and the
# headers, with Debian's emscripten (scripts/setup.sh installs it):
#   wasm/dist/text2hoi.mjs + .wasm                  single-threaded (the default; any page)
#   wasm/dist/text2hoi-threads.mjs + .wasm + .worker.js
#                                                   pthreads (needs SharedArrayBuffer: Node,
#                                                   or a cross-origin isolated page)
# Each is rebuilt only when an input is newer than its .wasm; --force rebuilds both. See
# wasm/README.md for the flags' reasons.
set -euo pipefail
cd "$(dirname "$0")/.."

out=wasm/dist
mkdir -p "$out"
force=0
[ "${1:-}" = "--force" ] && force=1

# Debian's emcc runs its JavaScript optimiser with Debian's node modules (acorn, terser).
export NODE_PATH=/usr/share/nodejs
source wasm/flags.sh
common=(
  -lembind
  -sMODULARIZE=1 -sEXPORT_ES6=1
  -sFILESYSTEM=0                # every input arrives as bytes
  -sALLOW_MEMORY_GROWTH=1 -sINITIAL_MEMORY=64MB -sMAXIMUM_MEMORY=2GB
)
single=(
  "${wasm_compile_flags[@]}" "${common[@]}"
  -sEXPORT_NAME=createText2HOI
  -sENVIRONMENT=web,worker      # node loads it too: wasm/index.js hands it the .wasm bytes
)
threads=(
  "${wasm_compile_flags[@]}" -pthread "${common[@]}"
  -sUSE_PTHREADS=1
  -sEXPORT_NAME=createText2HOIThreads   # pthreads + MODULARIZE: a name other than Module
  # The glue's Node path spawns worker_threads; wasm/src/node_prelude.js gives that ES
  # module the require/__dirname this emscripten's Node code expects.
  -sENVIRONMENT=web,worker,node
  --extern-pre-js wasm/src/node_prelude.js
  -sNODEJS_CATCH_EXIT=0 -sNODEJS_CATCH_REJECTION=0   # a library installs no process handlers
  # Workers made before the module starts (and waited for): the pool's threads are created
  # synchronously inside generate(), which a Worker started later could never join. Their
  # number is the factory's setting pthreadPoolSize, chosen by wasm/index.js (the threads
  # asked for − 1; by default min(CPUs, 8) − 1).
  -sPTHREAD_POOL_SIZE=Module.pthreadPoolSize
  -sPTHREAD_POOL_SIZE_STRICT=2  # never block on a Worker that cannot start: EAGAIN instead
  -Wno-pthreads-mem-growth      # JS views of a growable shared heap are re-checked: fine here
)

inputs_newer() { [ -n "$(find include wasm/src wasm/build.sh wasm/flags.sh -newer "$1" -type f | head -1)" ]; }

build() { # name, flags...
  local name=$1
  shift
  if [ $force = 0 ] && [ -f "$out/$name.wasm" ] && [ -f "$out/$name.mjs" ] && ! inputs_newer "$out/$name.wasm"; then
    echo "wasm: $out/$name.wasm is up to date"
    return
  fi
  emcc "$@" wasm/src/bindings.cpp "${wasm_library_sources[@]}" -o "$out/$name.mjs"
  echo "wasm: wrote $out/$name.mjs and $out/$name.wasm ($(stat -c %s "$out/$name.wasm") bytes)"
}

build text2hoi "${single[@]}"
build text2hoi-threads "${threads[@]}"
# The pthread worker script is a classic script (require() under Node): in a package of
# "type": "module" Node would load this .js as an ES module, so dist/ says otherwise.
echo '{ "type": "commonjs" }' > "$out/package.json"
