# Runs EXE with ARGS (a ;-list), checks the exit code and optional stdout/stderr regexes.
# RETRY_REGEX: a failure whose output matches it is the host's, not the program's (a real-time run
# starved by the VM): the run is repeated once, the first run's output kept in the log.
execute_process(COMMAND ${EXE} ${ARGS} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 120)
if(RETRY_REGEX AND NOT rc STREQUAL "${EXPECTED_EXIT}" AND "${out}${err}" MATCHES "${RETRY_REGEX}")
  message(WARNING "exit code ${rc} and the output matches '${RETRY_REGEX}': running once more\n"
                  "stdout:\n${out}\nstderr:\n${err}")
  execute_process(COMMAND ${EXE} ${ARGS} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 120)
endif()
if(NOT rc STREQUAL "${EXPECTED_EXIT}")
  message(FATAL_ERROR "exit code ${rc}, expected ${EXPECTED_EXIT}\nstdout:\n${out}\nstderr:\n${err}")
endif()
if(STDOUT_REGEX AND NOT out MATCHES "${STDOUT_REGEX}")
  message(FATAL_ERROR "stdout does not match '${STDOUT_REGEX}':\n${out}\nstderr:\n${err}")
endif()
if(STDERR_REGEX AND NOT err MATCHES "${STDERR_REGEX}")
  message(FATAL_ERROR "stderr does not match '${STDERR_REGEX}':\n${err}")
endif()
# FILE: a file the command must have written; FILE_REGEX: what it must contain.
if(FILE)
  if(NOT EXISTS "${FILE}")
    message(FATAL_ERROR "the command did not write ${FILE}\nstderr:\n${err}")
  endif()
  file(READ "${FILE}" content)
  if(FILE_REGEX AND NOT content MATCHES "${FILE_REGEX}")
    message(FATAL_ERROR "${FILE} does not match '${FILE_REGEX}'")
  endif()
endif()
message(STATUS "ok: exit ${rc}")
