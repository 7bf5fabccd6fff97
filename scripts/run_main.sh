#!/usr/bin/env bash
# README command (1): installs what is needed, builds the text2hoi tool and runs the main
# job on the embedded default model (models/text2hoi-default.t2h.gguf): text in, animated
# GLB (and JSON of every per-frame value) out, in out/. Extra arguments go to
# `text2hoi generate` (e.g. --steps 100 for a faster, respaced run; --seed 3).
set -euo pipefail
cd "$(dirname "$0")/.."
prompt=${1:-"Pass the mug from the left hand to the right hand."}
shift || true

bash scripts/setup.sh
build=${T2H_BUILD_DIR:-build/main}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DT2H_BUILD_TESTS=OFF -DT2H_BUILD_EXAMPLES=ON >/dev/null
cmake --build "$build" -j "$(nproc)" --target text2hoi_cli

mkdir -p out
"$build/examples/text2hoi" generate "$prompt" --out out/text2hoi.glb --json out/text2hoi.json --force "$@"
echo "open out/text2hoi.glb in any glTF viewer (three.js, Blender), or the page in web/"
