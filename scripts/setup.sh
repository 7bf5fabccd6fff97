#!/usr/bin/env bash
# Installs everything text2hoi needs from Debian's packages. Idempotent: when every
# package is already present it changes nothing and does not touch the network.
set -euo pipefail

packages=(
  cmake g++ clang make                 # build (g++ 12 and clang 14 are both supported)
  valgrind                             # memcheck of a CLI generation (scripts/run_tests.sh)
  libeigen3-dev libglm-dev libnanoflann-dev doctest-dev
  python3 python3-numpy python3-torch  # weights_tools/ and the PyTorch parity tests
  python3-regex                        # CLIP's tokenizer split (reference/clip_tokenizer.py)
  libopenblas0-openmp                  # fast BLAS for torch (the pthread variant fights its OpenMP)
  nodejs                               # node + npm: glTF validation, the WASM package tests
  emscripten                           # the WebAssembly build (wasm/build.sh; 3.1.6 on Debian 12)
  chromium                             # headless browser of the page's test (driven by playwright-core)
  blender                              # the GLB imported as a user would (tests/blender_import.py)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} Debian packages present"
else
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# npm packages, pinned by each folder's package-lock.json: the node-side tests, the
# MIT hand mesh the open hand model is built from, and the page's three.js and its test's
# playwright-core (web/). A folder is reinstalled only when its lock file is newer than
# the installed tree.
root=$(cd "$(dirname "$0")/.." && pwd)
for folder in tests/node weights_tools/open_hand web; do
  cd "$root/$folder"
  if [ ! -d node_modules ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
    npm ci --no-audit --no-fund --loglevel=error
  fi
done
