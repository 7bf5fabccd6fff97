# The command-line tool: `text2hoi generate` (text → animated GLB + JSON) and `text2hoi inspect`.
add_executable(text2hoi_cli text2hoi_cli.cpp)
set_target_properties(text2hoi_cli PROPERTIES OUTPUT_NAME text2hoi)
target_link_libraries(text2hoi_cli PRIVATE text2hoi::text2hoi t2h_build_flags)
install(TARGETS text2hoi_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# The embedded default model (models/): installed to share/text2hoi, where the tool looks
# first; from the build tree it falls back to the source tree's copy.
set(T2H_DEFAULT_MODEL ${PROJECT_SOURCE_DIR}/models/text2hoi-default.t2h.gguf)
target_compile_definitions(text2hoi_cli PRIVATE
  T2H_DEFAULT_WEIGHTS="${CMAKE_INSTALL_FULL_DATADIR}/text2hoi/text2hoi-default.t2h.gguf"
  T2H_SOURCE_WEIGHTS="${T2H_DEFAULT_MODEL}")
install(FILES ${T2H_DEFAULT_MODEL} DESTINATION ${CMAKE_INSTALL_DATADIR}/text2hoi)

# The embedding examples: documentation that compiles here and runs under ctest on a
# small model (tests/CMakeLists.txt). Each takes the weight file as its first argument.
foreach(example minimal custom_mesh batch streaming)
  add_executable(example_${example} ${example}.cpp)
  target_link_libraries(example_${example} PRIVATE text2hoi::text2hoi t2h_build_flags)
endforeach()
find_package(Threads REQUIRED)
target_link_libraries(example_batch PRIVATE Threads::Threads)
# Plain C through text2hoi/c_api.h, linked with the one C++ file that compiles its implementation.
enable_language(C)
add_executable(example_c_api c_api_example.c c_api_impl.cpp)
set_target_properties(example_c_api PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_link_libraries(example_c_api PRIVATE text2hoi::text2hoi t2h_build_flags)
