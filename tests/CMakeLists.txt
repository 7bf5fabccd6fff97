# The test suite: doctest executables (one per header family), the Python halves of the
# cross-language checks, and the install-tree consumer. Everything runs under ctest.
find_package(doctest REQUIRED)

if(T2H_PARITY_TESTS)
  execute_process(COMMAND ${T2H_PYTHON} -c "import numpy, torch" RESULT_VARIABLE T2H_PYTHON_BAD OUTPUT_QUIET ERROR_QUIET)
  if(T2H_PYTHON_BAD)
    message(FATAL_ERROR "The parity tests need numpy and torch in ${T2H_PYTHON}: run scripts/setup.sh "
                        "(or configure with -DT2H_PARITY_TESTS=OFF to build the C++-only tests).")
  endif()
endif()

set(T2H_FIXTURES ${CMAKE_CURRENT_BINARY_DIR}/fixtures)
file(MAKE_DIRECTORY ${T2H_FIXTURES})

add_library(t2h_doctest_main OBJECT unit/doctest_main.cpp)
target_link_libraries(t2h_doctest_main PUBLIC doctest::doctest)

# t2h_unit_test(name sources...): a doctest executable that knows where fixtures live.
function(t2h_unit_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE text2hoi::text2hoi t2h_build_flags t2h_doctest_main)
  target_compile_definitions(${name} PRIVATE T2H_FIXTURE_DIR="${T2H_FIXTURES}" T2H_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

# t2h_expect_failure(name code regex command...): passes when the command exits with
# code (a crash never does) and prints a match of regex: a clear, deliberate error.
function(t2h_expect_failure name code regex)
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} "-DCOMMAND=${ARGN}" -DEXPECT_CODE=${code} "-DEXPECT_REGEX=${regex}"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_failure.cmake)
endfunction()

t2h_unit_test(test_core unit/test_status_tensor.cpp unit/test_float_codec.cpp unit/test_rotation.cpp unit/test_parallel.cpp)
add_test(NAME core COMMAND test_core)

t2h_unit_test(test_weights unit/test_weights.cpp)
add_test(NAME weights COMMAND test_weights --test-suite-exclude=roundtrip)

t2h_unit_test(test_mesh_io unit/test_mesh_io.cpp)
add_test(NAME mesh_io COMMAND test_mesh_io)

t2h_unit_test(test_placement unit/test_placement.cpp)
add_test(NAME placement COMMAND test_placement)

t2h_unit_test(test_hold unit/test_hold.cpp)
add_test(NAME hold COMMAND test_hold)

t2h_unit_test(test_touch unit/test_touch.cpp)
add_test(NAME touch COMMAND test_touch)
t2h_unit_test(test_constraints unit/test_constraints.cpp)
add_test(NAME constraints COMMAND test_constraints)

t2h_unit_test(test_gltf unit/test_gltf.cpp)
add_test(NAME gltf COMMAND test_gltf)
set_tests_properties(gltf PROPERTIES FIXTURES_SETUP gltf_files)
find_program(T2H_NODE node)
if(T2H_NODE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/node/node_modules/gltf-validator)
  add_test(NAME gltf_validator_animated COMMAND ${T2H_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/validate_gltf.mjs ${T2H_FIXTURES}/sample.glb)
  add_test(NAME gltf_validator_still COMMAND ${T2H_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/validate_gltf.mjs ${T2H_FIXTURES}/still.glb)
  set_tests_properties(gltf_validator_animated gltf_validator_still PROPERTIES FIXTURES_REQUIRED gltf_files)
else()
  message(FATAL_ERROR "glTF validation needs node and tests/node/node_modules: run scripts/setup.sh")
endif()

set(PY ${T2H_PYTHON})
set(TOOLS ${PROJECT_SOURCE_DIR}/weights_tools)
add_test(NAME python_gguf COMMAND ${PY} ${TOOLS}/tests/test_t2h_gguf.py)

# Python writes A -> C++ reads it (bit-exact values) and writes B -> Python checks B == A.
add_test(NAME roundtrip_python_writes COMMAND ${PY} ${TOOLS}/tests/roundtrip.py write ${T2H_FIXTURES}/roundtrip_a.t2h.gguf)
set_tests_properties(roundtrip_python_writes PROPERTIES FIXTURES_SETUP roundtrip_a)
add_test(NAME roundtrip_cpp COMMAND test_weights --test-suite=roundtrip)
set_tests_properties(roundtrip_cpp PROPERTIES FIXTURES_REQUIRED roundtrip_a FIXTURES_SETUP roundtrip_b)
add_test(NAME roundtrip_python_checks COMMAND ${PY} ${TOOLS}/tests/roundtrip.py check
  ${T2H_FIXTURES}/roundtrip_a.t2h.gguf ${T2H_FIXTURES}/roundtrip_b.t2h.gguf)
set_tests_properties(roundtrip_python_checks PROPERTIES FIXTURES_REQUIRED roundtrip_b)

if(T2H_PARITY_TESTS)
  add_test(NAME open_hand COMMAND ${PY} ${TOOLS}/tests/test_open_hand.py)
  add_test(NAME synth_data COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_synth.py)
  add_test(NAME train_code COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_train.py)
  # The whole training command at toy size (data, every stage, export), from a clean work
  # folder; the CLI then runs on the file it wrote.
  set(T2H_TRAIN_SMOKE ${T2H_FIXTURES}/train_smoke)
  add_test(NAME train_smoke_clean COMMAND ${CMAKE_COMMAND} -E rm -rf ${T2H_TRAIN_SMOKE})
  add_test(NAME train_default_smoke COMMAND ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}
    -o ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf)
  set_tests_properties(train_smoke_clean PROPERTIES FIXTURES_SETUP train_smoke_clean)
  set_tests_properties(train_default_smoke PROPERTIES FIXTURES_REQUIRED train_smoke_clean FIXTURES_SETUP train_smoke
    PASS_REGULAR_EXPRESSION "texthom_warm: step 2/2.*texthom_heads: refit on 2 batches.*export: wrote .*smoke.t2h.gguf" TIMEOUT 900)
  # The refiner retrained alone on the smoke file's stages 3-6 (--stages-from, which gives the
  # work folder its vocabulary), a file whose vocabulary is not the work folder's refused, and
  # a file this script did not make (the demo model) refused in a fresh folder.
  add_test(NAME train_default_smoke_refit COMMAND ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/refit
    --stages-from ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf -o ${T2H_TRAIN_SMOKE}/refit/refit.t2h.gguf --force)
  set_tests_properties(train_default_smoke_refit PROPERTIES FIXTURES_REQUIRED train_smoke
    PASS_REGULAR_EXPRESSION "refiner: step 3/3.*export: wrote .*refit.t2h.gguf" TIMEOUT 900)
  t2h_expect_failure(train_default_refit_wrong_vocabulary 1
    "text2hoi-default.t2h.gguf' has another vocabulary than the work directory's bpe.txt.gz"
    ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/refit
    --stages-from ${PROJECT_SOURCE_DIR}/models/text2hoi-default.t2h.gguf -o ${T2H_TRAIN_SMOKE}/refit/never.t2h.gguf)
  set_tests_properties(train_default_refit_wrong_vocabulary PROPERTIES FIXTURES_REQUIRED train_smoke
    DEPENDS train_default_smoke_refit)
  t2h_expect_failure(train_default_refit_foreign_file 1 "demo.t2h.gguf' was not made by this script"
    ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/foreign --stages-from ${T2H_FIXTURES}/demo.t2h.gguf
    -o ${T2H_TRAIN_SMOKE}/foreign/never.t2h.gguf)
  set_tests_properties(train_default_refit_foreign_file PROPERTIES FIXTURES_REQUIRED "train_smoke;demo_model")
  # The motion stage (its matmuls in bfloat16) and the refiner trained anew on the smoke file's stages 3-5.
  add_test(NAME train_default_smoke_retrain_motion COMMAND ${PY} ${TOOLS}/train_default.py --size smoke
    --work ${T2H_TRAIN_SMOKE}/remotion --stages-from ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf --retrain-motion --bfloat16
    -o ${T2H_TRAIN_SMOKE}/remotion/remotion.t2h.gguf --force)
  set_tests_properties(train_default_smoke_retrain_motion PROPERTIES FIXTURES_REQUIRED train_smoke
    PASS_REGULAR_EXPRESSION "texthom: step 3/3.*texthom_calm: step 2/2.*texthom_heads: refit.*refiner: step 3/3.*export: wrote .*remotion.t2h.gguf" TIMEOUT 900)
  # The smoke file's motion stage with its heads refit, then the refiner on it; --refit-heads
  # beside --retrain-motion (which refits anyway) refused.
  add_test(NAME train_default_smoke_refit_heads COMMAND ${PY} ${TOOLS}/train_default.py --size smoke
    --work ${T2H_TRAIN_SMOKE}/reheads --stages-from ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf --refit-heads
    -o ${T2H_TRAIN_SMOKE}/reheads/reheads.t2h.gguf --force)
  set_tests_properties(train_default_smoke_refit_heads PROPERTIES FIXTURES_REQUIRED train_smoke
    PASS_REGULAR_EXPRESSION "texthom_heads: refit on 2 batches.*refiner: step 3/3.*export: wrote .*reheads.t2h.gguf" TIMEOUT 900)
  t2h_expect_failure(train_default_refit_heads_with_retrain 1 "--refit-heads is for the motion stage of --stages-from FILE"
    ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/reheads --stages-from
    ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf --retrain-motion --refit-heads -o ${T2H_TRAIN_SMOKE}/reheads/never.t2h.gguf)
  set_tests_properties(train_default_refit_heads_with_retrain PROPERTIES FIXTURES_REQUIRED train_smoke)
  t2h_expect_failure(train_default_retrain_motion_alone 1 "--retrain-motion needs --stages-from FILE"
    ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/remotion --retrain-motion
    -o ${T2H_TRAIN_SMOKE}/remotion/never.t2h.gguf)
  set_tests_properties(train_default_retrain_motion_alone PROPERTIES FIXTURES_REQUIRED train_smoke)
  t2h_expect_failure(train_default_bfloat16_without_motion 1 "--bfloat16 is the motion stage's training"
    ${PY} ${TOOLS}/train_default.py --size smoke --work ${T2H_TRAIN_SMOKE}/remotion --stages-from
    ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf --bfloat16 -o ${T2H_TRAIN_SMOKE}/remotion/never.t2h.gguf)
  set_tests_properties(train_default_bfloat16_without_motion PROPERTIES FIXTURES_REQUIRED train_smoke)
  # A work folder is reused only by the run that made it (each stage also checks its own
  # recipe: test_train.py).
  t2h_expect_failure(train_default_other_seed 1 "holds 120 sequences of seed 0, this run wants 120 of seed 1: use a new --work folder"
    ${PY} ${TOOLS}/train_default.py --size smoke --seed 1 --work ${T2H_TRAIN_SMOKE} -o ${T2H_TRAIN_SMOKE}/never.t2h.gguf)
  set_tests_properties(train_default_other_seed PROPERTIES FIXTURES_REQUIRED train_smoke)
  add_test(NAME evaluate COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_evaluate.py)
  add_test(NAME plausibility COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_plausibility.py)
  add_test(NAME reference_state_dicts COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_reference_state_dicts.py)
  t2h_unit_test(test_ops unit/test_ops.cpp)
  add_test(NAME op_references COMMAND ${PY} ${TOOLS}/tests/make_op_references.py ${T2H_FIXTURES}/op_references.t2h.gguf)
  set_tests_properties(op_references PROPERTIES FIXTURES_SETUP op_references)
  add_test(NAME ops_vs_pytorch COMMAND test_ops)
  set_tests_properties(ops_vs_pytorch PROPERTIES FIXTURES_REQUIRED op_references)
  set(T2H_CLIP_VOCAB "${PROJECT_SOURCE_DIR}/../shared/data/clip/bpe_simple_vocab_16e6.txt.gz" CACHE FILEPATH
      "CLIP's bpe_simple_vocab_16e6.txt.gz, read by the tokenizer and CLIP parity tests (never copied into the repo)")
  # The converter refuses another dataset's checkpoints and keeps the dataset's pose mean.
  add_test(NAME convert_checks_dataset COMMAND ${PY} -m unittest discover -s ${TOOLS}/tests -p test_convert.py)
  set_tests_properties(convert_checks_dataset PROPERTIES ENVIRONMENT T2H_CLIP_VOCAB=${T2H_CLIP_VOCAB})
  t2h_unit_test(test_tokenizer unit/test_tokenizer.cpp)
  add_test(NAME tokenizer_references COMMAND ${PY} ${TOOLS}/tests/parity_tokenizer.py ${T2H_FIXTURES}/tokenizer.t2h.gguf
    ${T2H_FIXTURES}/tokenizer_synthetic.t2h.gguf --vocab ${T2H_CLIP_VOCAB})
  set_tests_properties(tokenizer_references PROPERTIES FIXTURES_SETUP tokenizer_refs)
  add_test(NAME tokenizer_vs_python COMMAND test_tokenizer)
  set_tests_properties(tokenizer_vs_python PROPERTIES FIXTURES_REQUIRED tokenizer_refs)
  t2h_unit_test(test_clip unit/test_clip.cpp)
  add_test(NAME clip_references COMMAND ${PY} ${TOOLS}/tests/parity_clip.py ${T2H_FIXTURES}/clip.t2h.gguf --vocab ${T2H_CLIP_VOCAB})
  set_tests_properties(clip_references PROPERTIES FIXTURES_SETUP clip_refs)
  add_test(NAME clip_vs_pytorch COMMAND test_clip)
  set_tests_properties(clip_vs_pytorch PROPERTIES FIXTURES_REQUIRED clip_refs)
  t2h_unit_test(test_geometry unit/test_geometry.cpp)
  add_test(NAME geometry_references COMMAND ${PY} ${TOOLS}/tests/parity_geometry.py ${T2H_FIXTURES}/geometry.t2h.gguf)
  set_tests_properties(geometry_references PROPERTIES FIXTURES_SETUP geometry_refs)
  add_test(NAME geometry_vs_pytorch COMMAND test_geometry)
  set_tests_properties(geometry_vs_pytorch PROPERTIES FIXTURES_REQUIRED geometry_refs)
  t2h_unit_test(test_pointnet unit/test_pointnet.cpp)
  add_test(NAME pointnet_references COMMAND ${PY} ${TOOLS}/tests/parity_pointnet.py ${T2H_FIXTURES}/pointnet.t2h.gguf)
  set_tests_properties(pointnet_references PROPERTIES FIXTURES_SETUP pointnet_refs)
  add_test(NAME pointnet_vs_pytorch COMMAND test_pointnet)
  set_tests_properties(pointnet_vs_pytorch PROPERTIES FIXTURES_REQUIRED pointnet_refs)
  t2h_unit_test(test_cvae unit/test_cvae.cpp)
  add_test(NAME cvae_references COMMAND ${PY} ${TOOLS}/tests/parity_cvae.py ${T2H_FIXTURES}/cvae.t2h.gguf)
  set_tests_properties(cvae_references PROPERTIES FIXTURES_SETUP cvae_refs)
  add_test(NAME cvae_vs_pytorch COMMAND test_cvae)
  set_tests_properties(cvae_vs_pytorch PROPERTIES FIXTURES_REQUIRED cvae_refs)
  t2h_unit_test(test_refiner unit/test_refiner.cpp)
  add_test(NAME refiner_references COMMAND ${PY} ${TOOLS}/tests/parity_refiner.py ${T2H_FIXTURES}/refiner.t2h.gguf)
  set_tests_properties(refiner_references PROPERTIES FIXTURES_SETUP refiner_refs)
  add_test(NAME refiner_vs_pytorch COMMAND test_refiner)
  set_tests_properties(refiner_vs_pytorch PROPERTIES FIXTURES_REQUIRED refiner_refs)
  t2h_unit_test(test_settle unit/test_settle.cpp)
  add_test(NAME settle_references COMMAND ${PY} ${TOOLS}/tests/parity_settle.py ${T2H_FIXTURES}/settle.t2h.gguf)
  set_tests_properties(settle_references PROPERTIES FIXTURES_SETUP settle_refs)
  add_test(NAME settle_vs_numpy COMMAND test_settle)
  set_tests_properties(settle_vs_numpy PROPERTIES FIXTURES_REQUIRED settle_refs)
  t2h_unit_test(test_hand unit/test_hand.cpp)
  add_test(NAME hand_references COMMAND ${PY} ${TOOLS}/tests/parity_hand.py
    ${T2H_FIXTURES}/hand_flat.t2h.gguf ${T2H_FIXTURES}/hand_mean.t2h.gguf)
  set_tests_properties(hand_references PROPERTIES FIXTURES_SETUP hand_refs)
  add_test(NAME hand_vs_pytorch COMMAND test_hand)
  set_tests_properties(hand_vs_pytorch PROPERTIES FIXTURES_REQUIRED hand_refs)
  t2h_unit_test(test_denoiser unit/test_denoiser.cpp)
  t2h_unit_test(test_sampler unit/test_sampler.cpp)
  add_test(NAME texthom_references COMMAND ${PY} ${TOOLS}/tests/parity_texthom.py ${T2H_FIXTURES}/texthom.t2h.gguf)
  set_tests_properties(texthom_references PROPERTIES FIXTURES_SETUP texthom_refs)
  add_test(NAME texthom_vs_pytorch COMMAND test_denoiser)
  add_test(NAME sampler_vs_pytorch COMMAND test_sampler --test-suite-exclude=slow)
  set_tests_properties(texthom_vs_pytorch sampler_vs_pytorch PROPERTIES FIXTURES_REQUIRED texthom_refs)
  # The sampler alone at paper size over 1000 steps (minutes; the paper-size end-to-end
  # run below covers it in CI): opt in with -DT2H_SLOW_TESTS=ON, then `ctest -L slow`.
  option(T2H_SLOW_TESTS "Also register the sampler-only paper-size run (label 'slow')" OFF)
  if(T2H_SLOW_TESTS)
    add_test(NAME texthom_slow_references COMMAND ${PY} ${TOOLS}/tests/parity_texthom.py --slow ${T2H_FIXTURES}/texthom_slow.t2h.gguf)
    set_tests_properties(texthom_slow_references PROPERTIES FIXTURES_SETUP texthom_slow_refs LABELS slow TIMEOUT 3600)
    add_test(NAME sampler_paper_vs_pytorch COMMAND test_sampler --test-suite=slow)
    set_tests_properties(sampler_paper_vs_pytorch PROPERTIES FIXTURES_REQUIRED texthom_slow_refs LABELS slow TIMEOUT 3600)
  endif()
endif()

# find_package(text2hoi) from an installed prefix, in a separate tiny project.
add_test(NAME install_consumer COMMAND ${CMAKE_COMMAND}
  -DT2H_BUILD_DIR=${PROJECT_BINARY_DIR} -DCONSUMER_SOURCE=${CMAKE_CURRENT_SOURCE_DIR}/consumer
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work -DCXX=${CMAKE_CXX_COMPILER}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)

# End to end (PyTorch reference pipeline vs the C++ one on a converted file, 1000 steps):
# the small architecture, and the paper's (label slow: minutes, so not under sanitizers).
if(T2H_PARITY_TESTS)
  t2h_unit_test(test_pipeline unit/test_pipeline.cpp)
  foreach(size small paper)
    add_test(NAME e2e_${size}_references COMMAND ${PY} ${TOOLS}/tests/e2e_pipeline.py ${T2H_FIXTURES}/e2e_${size}
      --size ${size} --vocab ${T2H_CLIP_VOCAB})
    set_tests_properties(e2e_${size}_references PROPERTIES FIXTURES_SETUP e2e_${size})
    add_test(NAME e2e_${size}_vs_pytorch COMMAND test_pipeline)
    set_tests_properties(e2e_${size}_vs_pytorch PROPERTIES FIXTURES_REQUIRED e2e_${size}
      ENVIRONMENT T2H_E2E_DIR=${T2H_FIXTURES}/e2e_${size})
    if(size STREQUAL "paper")
      set_tests_properties(e2e_${size}_references e2e_${size}_vs_pytorch PROPERTIES LABELS slow TIMEOUT 2400)
    endif()
  endforeach()
  if(T2H_BUILD_BENCH)
    # The benchmark's three programs on the small end-to-end model, 2 repeats, 2 steps
    # (label bench; seconds): every row is in each output. No time is checked.
    set(BENCH ${T2H_FIXTURES}/bench/e2e_small)
    file(MAKE_DIRECTORY ${BENCH})
    set(BENCH_ARGS ${T2H_FIXTURES}/e2e_small/model.t2h.gguf --object ${T2H_FIXTURES}/e2e_small/object.obj --repeats 2 --steps 2 --threads 1)
    set(BENCH_ROWS "CLIP text encode.*denoiser step, 100 frames.*denoiser step, 150 frames.*generation, 2 steps.*refiner, 150 frames.*hand layer, 150 frames.*GEMM 512x2048x512.*GEMM 1024x1024x1024.*GEMM peak.*peak RSS")
    add_test(NAME bench_cpp COMMAND t2h_bench ${BENCH_ARGS} --json ${BENCH}/cpp.json)
    add_test(NAME bench_reference COMMAND ${PY} ${TOOLS}/bench_reference.py ${BENCH_ARGS} --json ${BENCH}/pytorch.json)
    add_test(NAME bench_table COMMAND ${PY} ${PROJECT_SOURCE_DIR}/bench/compare.py ${BENCH})
    set_tests_properties(bench_cpp bench_reference PROPERTIES FIXTURES_REQUIRED e2e_small PASS_REGULAR_EXPRESSION "${BENCH_ROWS}")
    string(REPLACE "generation, 2 steps" "sampler step, 150 frames, stage classes.*generation, 2 steps" BENCH_CPP_ROWS "${BENCH_ROWS}")
    set_tests_properties(bench_cpp PROPERTIES FIXTURES_SETUP bench_cpp PASS_REGULAR_EXPRESSION "${BENCH_CPP_ROWS}")
    set_tests_properties(bench_reference PROPERTIES FIXTURES_SETUP bench_reference)
    set_tests_properties(bench_table PROPERTIES FIXTURES_REQUIRED "bench_cpp;bench_reference"
      PASS_REGULAR_EXPRESSION "${BENCH_ROWS}.*target: generation.*target: denoiser step")
    set_tests_properties(bench_cpp bench_reference bench_table PROPERTIES LABELS bench)
  endif()
  if(T2H_BUILD_EXAMPLES)
    # The main job through the CLI: text + mesh -> GLB (checked by the Khronos validator)
    # and JSON; an existing output is kept without --force, and the refusal is an error.
    set(E2E ${T2H_FIXTURES}/e2e_small)
    add_test(NAME cli_generate COMMAND text2hoi_cli generate "Pass the mug from the left hand to the right hand."
      --weights ${E2E}/model.t2h.gguf --object ${E2E}/object.obj --seed 5 --frames 40 --quiet
      --out ${E2E}/cli.glb --json ${E2E}/cli.json --force)
    set_tests_properties(cli_generate PROPERTIES FIXTURES_REQUIRED e2e_small FIXTURES_SETUP cli_glb
      PASS_REGULAR_EXPRESSION "length: 40 frames.*wrote .*cli.glb")
    add_test(NAME cli_generate_glb_valid COMMAND ${T2H_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/validate_gltf.mjs ${E2E}/cli.glb)
    t2h_expect_failure(cli_generate_keeps_existing 1 "cli.glb' exists: pass --force"
      $<TARGET_FILE:text2hoi_cli> generate x --weights ${E2E}/model.t2h.gguf --object ${E2E}/object.obj --out ${E2E}/cli.glb)
    t2h_expect_failure(cli_generate_unknown_object 2 "unknown object 'spaceship'"
      $<TARGET_FILE:text2hoi_cli> generate x --weights ${E2E}/model.t2h.gguf --object spaceship --out ${E2E}/never.glb)
    set_tests_properties(cli_generate_glb_valid cli_generate_keeps_existing PROPERTIES FIXTURES_REQUIRED cli_glb)
    set_tests_properties(cli_generate_unknown_object PROPERTIES FIXTURES_REQUIRED e2e_small)
  endif()
endif()

# The untrained demo model of README command (1) (random small networks of the release's
# shape, the open hand, a catalogue with one mesh, "mug"; seconds to make): the C API
# test and the examples run on it.
if(T2H_PARITY_TESTS)
  set(T2H_DEMO_MODEL ${T2H_FIXTURES}/demo.t2h.gguf)
  add_test(NAME open_hand_file COMMAND ${PY} ${TOOLS}/open_hand/build_open_hand.py --out ${T2H_FIXTURES}/open_hand.t2h.gguf)
  add_test(NAME demo_model COMMAND ${PY} ${TOOLS}/random_model.py --hand-file ${T2H_FIXTURES}/open_hand.t2h.gguf
    --vocab ${T2H_CLIP_VOCAB} -o ${T2H_DEMO_MODEL} --force)
  set_tests_properties(open_hand_file PROPERTIES FIXTURES_SETUP open_hand_file)
  set_tests_properties(demo_model PROPERTIES FIXTURES_REQUIRED open_hand_file FIXTURES_SETUP demo_model)
  t2h_unit_test(test_c_api unit/test_c_api.cpp)
  add_test(NAME c_api COMMAND test_c_api)
  set_tests_properties(c_api PROPERTIES FIXTURES_REQUIRED demo_model)
  t2h_unit_test(test_bf16 unit/test_bf16.cpp)
  add_test(NAME bf16 COMMAND test_bf16)
  if(NOT T2H_SANITIZE AND NOT T2H_TSAN)  # they replace malloc themselves
    # No allocation in the diffusion step loop through any entry point (issue #35).
    t2h_unit_test(test_step_allocations unit/test_step_allocations.cpp)
    add_test(NAME step_allocations COMMAND test_step_allocations)
  endif()
  if(T2H_BUILD_EXAMPLES)
    # Each example as a user runs it, a few frames long; the C one's GLB through the validator.
    set(EX ${T2H_FIXTURES}/examples)
    file(MAKE_DIRECTORY ${EX})
    add_test(NAME example_minimal COMMAND example_minimal ${T2H_DEMO_MODEL} 6)
    add_test(NAME example_custom_mesh COMMAND example_custom_mesh ${T2H_DEMO_MODEL} ${PROJECT_SOURCE_DIR}/examples/data/box.obj ${EX}/box.glb 6)
    add_test(NAME example_batch COMMAND example_batch ${T2H_DEMO_MODEL} 6)
    add_test(NAME example_streaming COMMAND example_streaming ${T2H_DEMO_MODEL} ${EX}/frame 6)
    add_test(NAME example_c_api COMMAND example_c_api ${T2H_DEMO_MODEL} ${EX}/c_api.glb 6)
    add_test(NAME example_c_api_glb_valid COMMAND ${T2H_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/validate_gltf.mjs ${EX}/c_api.glb)
    set_tests_properties(example_minimal PROPERTIES PASS_REGULAR_EXPRESSION "hand type: [a-z]+, object: mug, 6 frames")
    set_tests_properties(example_custom_mesh PROPERTIES PASS_REGULAR_EXPRESSION "box.glb: 6 frames of a 8-vertex mesh")
    set_tests_properties(example_batch PROPERTIES PASS_REGULAR_EXPRESSION "6 frames.*6 frames.*6 frames.*6 frames")
    set_tests_properties(example_streaming PROPERTIES PASS_REGULAR_EXPRESSION "6 frames at 30 fps: .*frame_005.obj")
    set_tests_properties(example_c_api PROPERTIES PASS_REGULAR_EXPRESSION "6 frames.*wrist in frame 0.*wrote .*c_api.glb" FIXTURES_SETUP c_api_glb)
    set_tests_properties(example_minimal example_custom_mesh example_batch example_streaming example_c_api PROPERTIES FIXTURES_REQUIRED demo_model)
    set_tests_properties(example_c_api_glb_valid PROPERTIES FIXTURES_REQUIRED c_api_glb)
  endif()
endif()

if(T2H_BUILD_EXAMPLES AND T2H_PARITY_TESTS)
  add_test(NAME cli_generate_trained_smoke COMMAND text2hoi_cli generate "Open the lidded box with your left hand."
    --weights ${T2H_TRAIN_SMOKE}/smoke.t2h.gguf --steps 20 --sampler ddim --out ${T2H_TRAIN_SMOKE}/smoke.glb
    --json ${T2H_TRAIN_SMOKE}/smoke.json --force --quiet)
  set_tests_properties(cli_generate_trained_smoke PROPERTIES FIXTURES_REQUIRED train_smoke
    PASS_REGULAR_EXPRESSION "hand type: (left|right|both); object: [a-z ]+; length: [0-9]+ frames")
  # What a person sees (weights_tools/evaluate/plausibility.py) on the embedded default, a
  # few paraphrased prompts at 20 DDIM steps, and the same rules on the smoke data's ground truth.
  add_test(NAME plausibility_ci COMMAND ${PY} ${TOOLS}/evaluate_plausibility.py
    --weights ${PROJECT_SOURCE_DIR}/models/text2hoi-default.t2h.gguf --cli $<TARGET_FILE:text2hoi_cli>
    --data ${T2H_TRAIN_SMOKE}/data --subset ci --work ${T2H_FIXTURES}/plausibility_ci)
  set_tests_properties(plausibility_ci PROPERTIES FIXTURES_REQUIRED train_smoke PASS_REGULAR_EXPRESSION " passed, 0 failed" TIMEOUT 600)
endif()

if(T2H_BUILD_EXAMPLES)
  # The embedded default model (models/, found without --weights): README command (1)'s
  # prompt, respaced to 50 steps; the text lookups must pick both hands and the mug.
  set(T2H_DEFAULT_OUT ${T2H_FIXTURES}/default_model)
  file(MAKE_DIRECTORY ${T2H_DEFAULT_OUT})
  add_test(NAME default_model_generate COMMAND text2hoi_cli generate "Pass the mug from the left hand to the right hand."
    --steps 50 --seed 1 --out ${T2H_DEFAULT_OUT}/pass.glb --json ${T2H_DEFAULT_OUT}/pass.json --force --quiet)
  set_tests_properties(default_model_generate PROPERTIES FIXTURES_SETUP default_model_glb
    PASS_REGULAR_EXPRESSION "hand type: both; object: mug; length: [0-9]+ frames")
  add_test(NAME default_model_glb_valid COMMAND ${T2H_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/node/validate_gltf.mjs ${T2H_DEFAULT_OUT}/pass.glb)
  set_tests_properties(default_model_glb_valid PROPERTIES FIXTURES_REQUIRED default_model_glb)
  add_test(NAME default_model_articulated COMMAND text2hoi_cli generate "Open the lidded box with your right hand."
    --steps 25 --sampler ddim --out ${T2H_DEFAULT_OUT}/open.glb --force --quiet)
  set_tests_properties(default_model_articulated PROPERTIES
    PASS_REGULAR_EXPRESSION "hand type: right; object: lidded box; length: [0-9]+ frames")
  # Settling is on by default (the JSON's hands differ from the refiner's) and --no-settle
  # gives the refiner's hands, the release's output.
  add_test(NAME default_model_no_settle COMMAND text2hoi_cli generate "Pass the mug from the left hand to the right hand."
    --steps 50 --seed 1 --no-settle --out ${T2H_DEFAULT_OUT}/raw.glb --json ${T2H_DEFAULT_OUT}/raw.json --force --quiet)
  set_tests_properties(default_model_no_settle PROPERTIES FIXTURES_SETUP default_model_raw)
  add_test(NAME default_model_settled COMMAND ${PY} -c "import json, sys
s, r = (json.load(open(p)) for p in sys.argv[1:])
assert r['right']['refined'] == s['right']['refined'], 'the refiner does not depend on settling'
assert r['right']['params'] == r['right']['refined'], 'with --no-settle the output is the refiner output'
assert r['object']['params'] == r['object']['coarse'], 'with --no-settle the object is the sampler output'
assert r['object']['coarse'] == s['object']['coarse'], 'the sampler does not depend on holding'
assert s['object']['params'] != s['object']['coarse'], 'holding moved nothing'
moved = max(abs(a - b) for u, v in zip(s['right']['params'], s['right']['refined']) for a, b in zip(u, v))
assert moved > 1e-3, 'settling moved nothing'
print('settled: hand vectors moved up to %.4f' % moved)" ${T2H_DEFAULT_OUT}/pass.json ${T2H_DEFAULT_OUT}/raw.json)
  set_tests_properties(default_model_settled PROPERTIES FIXTURES_REQUIRED "default_model_glb;default_model_raw")
  # The GLB in Blender (Debian's, headless), imported as a user would: hands, object,
  # animation, frame range, contact colours, poses against the JSON.
  find_program(T2H_BLENDER blender)
  if(T2H_BLENDER)
    add_test(NAME default_model_blender COMMAND ${PY} ${CMAKE_CURRENT_SOURCE_DIR}/blender_import.py ${T2H_BLENDER}
      ${T2H_DEFAULT_OUT}/pass.glb ${T2H_DEFAULT_OUT}/pass.json ${T2H_DEFAULT_OUT}/blender)
    set_tests_properties(default_model_blender PROPERTIES FIXTURES_REQUIRED default_model_glb PASS_REGULAR_EXPRESSION " passed, 0 failed")
  endif()
  # A user's mesh in other units, up axes and formats placed as the catalogue's objects sit.
  add_test(NAME cli_placement COMMAND ${PY} ${CMAKE_CURRENT_SOURCE_DIR}/cli_placement.py $<TARGET_FILE:text2hoi_cli>
    ${T2H_FIXTURES}/cli_placement)
  set_tests_properties(cli_placement PROPERTIES PASS_REGULAR_EXPRESSION " passed, 0 failed")
  # The GLB's contact colours: where its own hands touch its object (brute force over its
  # frames), the JSON's contact.touch at the same points, a low-poly mesh drawn finely enough.
  add_test(NAME glb_contact_colours COMMAND ${PY} ${CMAKE_CURRENT_SOURCE_DIR}/contact_colours.py $<TARGET_FILE:text2hoi_cli>
    ${T2H_FIXTURES}/contact_colours)
  set_tests_properties(glb_contact_colours PROPERTIES PASS_REGULAR_EXPRESSION " passed, 0 failed" TIMEOUT 600)
  add_test(NAME default_model_inspect COMMAND text2hoi_cli inspect ${PROJECT_SOURCE_DIR}/models/text2hoi-default.t2h.gguf)
  set_tests_properties(default_model_inspect PROPERTIES PASS_REGULAR_EXPRESSION "text2hoi\\.training\\.manifest")
endif()

if(T2H_BUILD_EXAMPLES)
  # Hostile command lines (issue #7): each refused with its message and exit code (2 = usage,
  # 1 = the library's error), never a crash; no output file appears.
  set(T2H_CLI_BAD ${T2H_FIXTURES}/cli_bad)
  file(MAKE_DIRECTORY ${T2H_CLI_BAD})
  file(WRITE ${T2H_CLI_BAD}/nan.ply "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n")
  function(t2h_cli_refuses name code regex)
    t2h_expect_failure(cli_refuses_${name} ${code} "${regex}"
      $<TARGET_FILE:text2hoi_cli> generate "Pick up the mug." --out ${T2H_CLI_BAD}/never.glb ${ARGN})
  endfunction()
  t2h_cli_refuses(frames_zero 2 "--frames must be a whole number 1 … 100000, got '0'" --frames 0)
  t2h_cli_refuses(frames_word 2 "--frames must be a whole number 1 … 100000, got 'abc'" --frames abc)
  t2h_cli_refuses(frames_too_many 2 "--frames must be a whole number 1 … 100000, got '100001'" --frames 100001)
  t2h_cli_refuses(frames_past_model_with_then 2 "--frames is each prompt's length with --then: 1 … 150 for this model" --frames 151 --then "Put it down.")
  t2h_cli_refuses(steps_one 2 "--steps must be a whole number 2" --steps 1)
  t2h_cli_refuses(steps_too_many 2 "--steps must be 2 … 1000 for this model \\(its schedule's steps\\), got 5000" --steps 5000)
  # Options bounded by the weight file are checked before any work: before the mesh is read.
  t2h_cli_refuses(steps_before_mesh 2 "--steps must be 2 … 1000 for this model" --steps 1001 --object /nonexistent/mug.obj)
  t2h_cli_refuses(frames_before_mesh 2 "--frames is each prompt's length with --then: 1 … 150 for this model" --frames 151 --then "Put it down." --object /nonexistent/mug.obj)
  t2h_cli_refuses(object_unknown 2 "unknown object 'spaceship'" --object spaceship)
  t2h_cli_refuses(max_triangles_without_mesh 2 "--object-max-triangles applies to a mesh file" --object-max-triangles 1000)
  t2h_cli_refuses(seed_negative 2 "--seed must be a whole number 0 … 2\\^64-1, got '-1'" --seed -1)
  t2h_cli_refuses(seed_overflow 2 "--seed must be a whole number 0 … 2\\^64-1" --seed 18446744073709551616)
  t2h_cli_refuses(threads 2 "--threads must be a whole number 0 … 256, got '999'" --threads 999)
  t2h_cli_refuses(guidance 2 "--guidance must be a number 0 … 20, got '21'" --guidance 21)
  t2h_cli_refuses(guidance_nan 2 "--guidance must be a number 0 … 20, got 'nan'" --guidance nan)
  t2h_cli_refuses(eta 2 "--eta must be a number 0 … 1, got '2'" --eta 2)
  t2h_cli_refuses(sampler 2 "--sampler must be ddpm or ddim, got 'foo'" --sampler foo)
  t2h_cli_refuses(precision 2 "--precision must be fp32 or bf16, got 'fp16'" --precision fp16)
  t2h_cli_refuses(hand 2 "--hand must be left, right or both, got 'middle'" --hand middle)
  t2h_cli_refuses(unknown_option 2 "unknown option '--bogus'" --bogus)
  t2h_cli_refuses(json_is_out 2 "--out and --json name the same file" --json ${T2H_CLI_BAD}/./never.glb)
  t2h_cli_refuses(missing_mesh 1 "cannot open '/nonexistent/mug.obj'" --object /nonexistent/mug.obj)
  t2h_cli_refuses(missing_weights 1 "cannot open '/nonexistent/w.t2h.gguf'" --weights /nonexistent/w.t2h.gguf)
  t2h_cli_refuses(nan_mesh 1 "nan.ply.*PLY vertex 1: has a NaN or infinite coordinate" --object ${T2H_CLI_BAD}/nan.ply)
  add_test(NAME cli_refusals_wrote_nothing COMMAND ${CMAKE_COMMAND} -DPATH=${T2H_CLI_BAD}/never.glb
    -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_absent.cmake)
  get_property(t2h_refusals DIRECTORY PROPERTY TESTS)
  list(FILTER t2h_refusals INCLUDE REGEX "^cli_refuses_")
  set_tests_properties(cli_refusals_wrote_nothing PROPERTIES DEPENDS "${t2h_refusals}")

  # Text that is empty or blank is refused as a bad command line (the usage hint follows);
  # 100 k characters, or emoji around words, still give a generation (2 steps); words past
  # the model's 22 tokens and a text without a word the vocabulary knows are notes.
  string(REPEAT "a" 100000 t2h_long_text)
  string(ASCII 1 7 27 t2h_controls)
  foreach(kind empty blank long emoji emoji_only controls cut)
    set(expect "length: 8 frames.*wrote .*text_${kind}.glb")
    if(kind STREQUAL "empty")
      set(text "")
      set(expect "TEXT is empty: say what the hands do.*see text2hoi --help")
    elseif(kind STREQUAL "blank")
      set(text " \t ")
      set(expect "TEXT is empty: say what the hands do.*see text2hoi --help")
    elseif(kind STREQUAL "long")
      set(text "${t2h_long_text}")
      set(expect "note: the model reads 20 tokens of text.*\"aaaa+…\" was left out.*${expect}")
    elseif(kind STREQUAL "emoji")
      set(text "🫖 ☕ pick up the mug 🙌")
    elseif(kind STREQUAL "emoji_only")
      set(text "🫖 ☕ 🙌")
      set(expect "note: the text has no word the model's vocabulary knows.*${expect}")
    elseif(kind STREQUAL "controls")
      set(text "${t2h_controls}[1m")
      set(expect "note: the text has no word the model's vocabulary knows.*${expect}")
    else()
      set(text "Pick up the mug with your right hand, lift it to your mouth, drink from it, and then put it down.")
      set(expect "note: the model reads 20 tokens of text \\(its context of 22 with the start and end tokens\\), so \", and then put it down.\" was left out.*${expect}")
    endif()
    add_test(NAME cli_text_${kind} COMMAND text2hoi_cli generate "${text}" --steps 2 --frames 8 --quiet --force
      --out ${T2H_CLI_BAD}/text_${kind}.glb)
    set_tests_properties(cli_text_${kind} PROPERTIES PASS_REGULAR_EXPRESSION "${expect}")
  endforeach()

  # Hostile and unusual input, round two (issue #38; tests/cli_hostile.py says what each does).
  set(t2h_hostile special_files force_json_folder outputs_first signal_diffusion signal_write)
  if(NOT T2H_SANITIZE)
    list(APPEND t2h_hostile large_mesh_memory)  # peak memory means nothing under AddressSanitizer
  endif()
  foreach(case ${t2h_hostile})
    add_test(NAME cli_${case} COMMAND ${PY} ${CMAKE_CURRENT_SOURCE_DIR}/cli_hostile.py $<TARGET_FILE:text2hoi_cli>
      ${T2H_FIXTURES}/cli_hostile ${case})
    set_tests_properties(cli_${case} PROPERTIES PASS_REGULAR_EXPRESSION " passed, 0 failed" TIMEOUT 300)
  endforeach()

  # Constrained generation (issue #34; tests/cli_constraints.py says what each does).
  foreach(case object_path continue refused then long)
    add_test(NAME cli_constraints_${case} COMMAND ${PY} ${CMAKE_CURRENT_SOURCE_DIR}/cli_constraints.py $<TARGET_FILE:text2hoi_cli>
      ${T2H_FIXTURES}/cli_constraints ${case})
    set_tests_properties(cli_constraints_${case} PROPERTIES PASS_REGULAR_EXPRESSION " passed, 0 failed" TIMEOUT 300)
  endforeach()

  # A failed run leaves the file it would have replaced as it was (--force or not).
  add_test(NAME cli_failed_run_keeps_output COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:text2hoi_cli>
    -DDIR=${T2H_CLI_BAD} -P ${CMAKE_CURRENT_SOURCE_DIR}/failed_run_keeps_output.cmake)
endif()

if(T2H_BUILD_EXAMPLES)
  add_test(NAME cli_inspect COMMAND text2hoi_cli inspect ${T2H_FIXTURES}/roundtrip_a.t2h.gguf)
  set_tests_properties(cli_inspect PROPERTIES FIXTURES_REQUIRED roundtrip_a
    PASS_REGULAR_EXPRESSION "t\\.f16 +F16 +\\[2, 3, 4\\]")
  t2h_expect_failure(cli_inspect_rejects_bad_file 1 "CMakeLists.txt.*not a GGUF weight file"
    $<TARGET_FILE:text2hoi_cli> inspect ${PROJECT_SOURCE_DIR}/CMakeLists.txt)
endif()

# The WebAssembly build, the npm package and the page (wasm/, web/): the plain build only.
if(T2H_PARITY_TESTS AND T2H_BUILD_EXAMPLES AND NOT T2H_SANITIZE)
  include(${PROJECT_SOURCE_DIR}/wasm/test/tests.cmake)
endif()
