# The compiler flags and library sources of the WebAssembly build, sourced by wasm/build.sh
# (the npm package's module) and scripts/bench.sh (t2h_bench under node), so both compile
# the headers alike. Paths are relative to the repository root.
wasm_compile_flags=(
  -std=c++17 -O3 -DNDEBUG -msimd128 -fno-exceptions
  -Wall -Wextra -Werror
  -Iinclude -isystem /usr/include/eigen3
  -DEIGEN_USE_BLAS              # Eigen's float GEMM/GEMV: the SIMD kernels of wasm/src/blas_simd.cpp
)
wasm_library_sources=(wasm/src/blas_simd.cpp)
