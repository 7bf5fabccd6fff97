# t2h_bench: the time of every stage on this machine (bench/README.md). scripts/bench.sh
# runs it beside the PyTorch reference and, compiled as the WebAssembly build compiles
# (wasm/flags.sh), under node.
add_executable(t2h_bench bench.cpp)
target_link_libraries(t2h_bench PRIVATE text2hoi::text2hoi t2h_build_flags)
