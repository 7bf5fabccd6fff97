# cmake -DCLI=text2hoi -DDIR=dir -P failed_run_keeps_output.cmake
# A run that fails after its options were accepted (--force given) must leave the
# existing output byte for byte as it was, and no temporary file.
set(out "${DIR}/kept.glb")
file(REMOVE "${out}")
execute_process(COMMAND ${CLI} generate "Pick up the mug." --steps 2 --frames 8 --quiet --out "${out}" RESULT_VARIABLE code)
if(NOT code EQUAL 0)
  message(FATAL_ERROR "the first run failed (${code})")
endif()
file(SHA256 "${out}" before)
# Two ways to fail after the options were accepted: the generation (a mesh with a NaN
# vertex) and the second output (a JSON in a folder that does not exist, so the GLB could
# be written but must not replace the old one alone); another seed, so a replaced GLB
# would differ.
foreach(bad "--object;${DIR}/nan.ply" "--json;${DIR}/no_such_folder/out.json")
  execute_process(COMMAND ${CLI} generate "Pick up the mug." --steps 2 --frames 8 --seed 7 --quiet --force ${bad}
    --out "${out}" RESULT_VARIABLE code ERROR_VARIABLE err)
  message("${err}")
  if(NOT code EQUAL 1)
    message(FATAL_ERROR "the failing run (${bad}) exited with ${code}, expected 1")
  endif()
  file(SHA256 "${out}" after)
  if(NOT before STREQUAL after)
    message(FATAL_ERROR "the failed run (${bad}) changed '${out}'")
  endif()
endforeach()
file(GLOB left "${DIR}/kept.glb.*" "${DIR}/.kept.glb*")
if(left)
  message(FATAL_ERROR "temporary files left behind: ${left}")
endif()
message("the failed runs left '${out}' as it was")
