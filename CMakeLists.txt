cmake_minimum_required(VERSION 3.16)
project(text2hoi VERSION 0.1.0 DESCRIPTION "Text-guided 3D hand-object interaction generation (Text2HOI), header-only C++17" LANGUAGES CXX)

# Tests and examples default on only when this is the top-level project, so that
# add_subdirectory() / FetchContent users get just the library target.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(T2H_TOP_LEVEL ON)
else()
  set(T2H_TOP_LEVEL OFF)
endif()
option(T2H_BUILD_TESTS "Build the test suite" ${T2H_TOP_LEVEL})
option(T2H_BUILD_EXAMPLES "Build the command-line tool and the examples" ${T2H_TOP_LEVEL})
option(T2H_BUILD_BENCH "Build t2h_bench, the benchmark (bench/README.md)" ${T2H_TOP_LEVEL})
option(T2H_BUILD_FUZZERS "Build the libFuzzer targets (clang)" OFF)
option(T2H_SANITIZE "Build our programs with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(T2H_TSAN "Build our programs with ThreadSanitizer (data races of the thread pool)" OFF)
option(T2H_AVX2 "Build our programs with AVX2 + FMA when this machine runs them (Eigen's fast kernels)" ON)
option(T2H_AVX512 "Build our programs with AVX-512 when this machine runs it (Eigen's 16-wide kernels; implies T2H_AVX2)" ON)
option(T2H_PARITY_TESTS "Tests that compare against PyTorch (need python3-torch)" ON)
option(T2H_WERROR "Treat compiler warnings as errors in our own targets" OFF)
set(T2H_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python with numpy (and torch for parity tests) used by the tests and tools")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
include(GNUInstallDirs)

# The library: headers only.
add_library(text2hoi INTERFACE)
add_library(text2hoi::text2hoi ALIAS text2hoi)
target_include_directories(text2hoi INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(text2hoi INTERFACE cxx_std_17)
target_link_libraries(text2hoi INTERFACE Eigen3::Eigen Threads::Threads)

# Flags of the project's own programs (warnings, SIMD, sanitizers), not pushed onto library users.
add_library(t2h_build_flags INTERFACE)
target_compile_options(t2h_build_flags INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${T2H_WERROR}>:-Werror>)
# The library is header-only, so SIMD flags are each program's choice; ours use the widest
# of AVX-512 and AVX2 + FMA that the build machine executes (Eigen's GEMM: AVX2 is ~4x the
# SSE2 default, AVX-512 up to 2x AVX2 again where the cores have full-width units).
include(CheckCXXSourceRuns)
set(T2H_AVX512_FLAGS -mavx512f -mavx512dq -mavx512vl -mavx512bw -mavx2 -mfma)
if(T2H_AVX512)
  string(REPLACE ";" " " CMAKE_REQUIRED_FLAGS "${T2H_AVX512_FLAGS}")
  check_cxx_source_runs("#include <immintrin.h>
    int main() { __m512 a = _mm512_set1_ps(1.f); a = _mm512_fmadd_ps(a, a, a); return _mm512_reduce_add_ps(a) == 32.f ? 0 : 1; }" T2H_HAVE_AVX512)
  unset(CMAKE_REQUIRED_FLAGS)
endif()
if(T2H_AVX2 OR T2H_AVX512)
  set(CMAKE_REQUIRED_FLAGS "-mavx2 -mfma")
  check_cxx_source_runs("#include <immintrin.h>
    int main() { __m256 a = _mm256_set1_ps(1.f); a = _mm256_fmadd_ps(a, a, a); return _mm256_cvtss_f32(a) == 2.f ? 0 : 1; }" T2H_HAVE_AVX2)
  unset(CMAKE_REQUIRED_FLAGS)
endif()
if(T2H_AVX512 AND T2H_HAVE_AVX512)
  target_compile_options(t2h_build_flags INTERFACE ${T2H_AVX512_FLAGS})
  # GCC 12's avx512fintrin.h trips its own -W(maybe-)uninitialized (GCC bug 105593, fixed in 13).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(t2h_build_flags INTERFACE -Wno-maybe-uninitialized -Wno-uninitialized)
  endif()
elseif(T2H_HAVE_AVX2)
  target_compile_options(t2h_build_flags INTERFACE -mavx2 -mfma)
endif()
if(T2H_SANITIZE)
  target_compile_options(t2h_build_flags INTERFACE -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_link_options(t2h_build_flags INTERFACE -fsanitize=address,undefined)
endif()
if(T2H_TSAN)
  target_compile_options(t2h_build_flags INTERFACE -g -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(t2h_build_flags INTERFACE -fsanitize=thread)
endif()

# install() + package config, so find_package(text2hoi) works from an installed prefix.
include(CMakePackageConfigHelpers)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS text2hoi EXPORT text2hoiTargets)
set(T2H_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/text2hoi)
install(EXPORT text2hoiTargets NAMESPACE text2hoi:: DESTINATION ${T2H_CMAKE_DIR})
configure_package_config_file(cmake/text2hoiConfig.cmake.in ${PROJECT_BINARY_DIR}/text2hoiConfig.cmake
  INSTALL_DESTINATION ${T2H_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/text2hoiConfigVersion.cmake COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/text2hoiConfig.cmake ${PROJECT_BINARY_DIR}/text2hoiConfigVersion.cmake DESTINATION ${T2H_CMAKE_DIR})

if(T2H_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(T2H_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(T2H_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(T2H_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
