# cmake -DPATH=file -P expect_absent.cmake: passes when the file does not exist.
if(EXISTS "${PATH}")
  message(FATAL_ERROR "'${PATH}' exists: a refused command wrote it")
endif()
