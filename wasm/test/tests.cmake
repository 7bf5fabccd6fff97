# The WebAssembly build, its npm package and the page's browser test, on the embedded
# default model (models/), or the demo model where the checkout has none. They do not
# depend on the native compiler, so the sanitizer build skips them.
set(T2H_WASM_MODEL ${PROJECT_SOURCE_DIR}/models/text2hoi-default.t2h.gguf)
set(T2H_WASM_MODEL_FIXTURE "")
if(NOT EXISTS ${T2H_WASM_MODEL})
  if(NOT T2H_DEMO_MODEL)
    message(WARNING "wasm/test/tests.cmake: neither the default model nor the demo model fixture: WebAssembly tests skipped")
    return()
  endif()
  set(T2H_WASM_MODEL ${T2H_DEMO_MODEL})
  set(T2H_WASM_MODEL_FIXTURE demo_model)
endif()
find_program(T2H_EMCC emcc)
if(NOT T2H_EMCC)
  message(FATAL_ERROR "The WebAssembly tests need Debian's emscripten: run scripts/setup.sh")
endif()
set(T2H_WASM_WORK ${T2H_FIXTURES}/wasm)
file(MAKE_DIRECTORY ${T2H_WASM_WORK})
# The generation both builds make: the native one's JSON is the package test's reference.
set(T2H_WASM_PROMPT "Pick up the mug with your right hand.")
set(T2H_WASM_SEED 7)
set(T2H_WASM_STEPS 50)

add_test(NAME wasm_build COMMAND bash ${PROJECT_SOURCE_DIR}/wasm/build.sh)
set_tests_properties(wasm_build PROPERTIES FIXTURES_SETUP wasm_module TIMEOUT 1800)

add_test(NAME wasm_native_reference COMMAND text2hoi_cli generate "${T2H_WASM_PROMPT}" --weights ${T2H_WASM_MODEL}
  --object mug --seed ${T2H_WASM_SEED} --steps ${T2H_WASM_STEPS} --out ${T2H_WASM_WORK}/native.glb
  --json ${T2H_WASM_WORK}/native.json --force --quiet)
set_tests_properties(wasm_native_reference PROPERTIES FIXTURES_REQUIRED "${T2H_WASM_MODEL_FIXTURE}" FIXTURES_SETUP wasm_native)

add_test(NAME wasm_package COMMAND ${T2H_NODE} --no-liftoff --test ${PROJECT_SOURCE_DIR}/wasm/test/package.test.mjs)
set_tests_properties(wasm_package PROPERTIES FIXTURES_REQUIRED "wasm_module;wasm_native;${T2H_WASM_MODEL_FIXTURE}" TIMEOUT 900
  ENVIRONMENT "T2H_MODEL=${T2H_WASM_MODEL};T2H_NATIVE_JSON=${T2H_WASM_WORK}/native.json;T2H_PROMPT=${T2H_WASM_PROMPT};T2H_OBJECT=mug;T2H_SEED=${T2H_WASM_SEED};T2H_STEPS=${T2H_WASM_STEPS};T2H_WORK=${T2H_WASM_WORK}/package")
add_test(NAME wasm_out_of_memory COMMAND ${T2H_NODE} --no-liftoff --test ${PROJECT_SOURCE_DIR}/wasm/test/out_of_memory.test.mjs)
set_tests_properties(wasm_out_of_memory PROPERTIES FIXTURES_REQUIRED "wasm_module;${T2H_WASM_MODEL_FIXTURE}" TIMEOUT 300
  ENVIRONMENT "T2H_MODEL=${T2H_WASM_MODEL}")

if(NOT EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/playwright-core)
  message(FATAL_ERROR "The browser test needs web/node_modules (three, playwright-core): run scripts/setup.sh")
endif()
add_test(NAME web_browser COMMAND ${T2H_NODE} --test ${PROJECT_SOURCE_DIR}/web/test/browser.test.mjs)
set_tests_properties(web_browser PROPERTIES FIXTURES_REQUIRED "wasm_module;${T2H_WASM_MODEL_FIXTURE}" TIMEOUT 900
  ENVIRONMENT "T2H_MODEL=${T2H_WASM_MODEL};T2H_WORK=${T2H_WASM_WORK}/browser")
