# `format-check` fails when a project source differs from .clang-format; `format` rewrites them.
find_program(CLANG_FORMAT_EXE NAMES clang-format clang-format-14)
if(CLANG_FORMAT_EXE)
  file(GLOB_RECURSE TS_FORMAT_SOURCES CONFIGURE_DEPENDS
       ${CMAKE_SOURCE_DIR}/kernels/*.[ch]pp ${CMAKE_SOURCE_DIR}/io/*.[ch]pp
       ${CMAKE_SOURCE_DIR}/hal/*.[ch]pp ${CMAKE_SOURCE_DIR}/firmware_bridge/*.[ch]pp
       ${CMAKE_SOURCE_DIR}/control/*.[ch]pp ${CMAKE_SOURCE_DIR}/apps/*.[ch]pp
       ${CMAKE_SOURCE_DIR}/tests/*.[ch]pp ${CMAKE_SOURCE_DIR}/perf/*.[ch]pp)
  add_custom_target(format-check
    COMMAND ${CLANG_FORMAT_EXE} --dry-run --Werror ${TS_FORMAT_SOURCES}
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
    COMMENT "Checking clang-format on the project's sources")
  add_custom_target(format
    COMMAND ${CLANG_FORMAT_EXE} -i ${TS_FORMAT_SOURCES}
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
    COMMENT "Formatting the project's sources")
else()
  message(STATUS "clang-format not found: the format-check target is unavailable")
endif()
