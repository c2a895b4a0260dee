# Command-line contract tests: run the real binary and check exit codes and output.
function(ts_cli_test name expected_exit)
  cmake_parse_arguments(ARG "" "STDOUT;STDERR" "ARGS" ${ARGN})
  add_test(NAME cli:${name}
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:tissue-scan> "-DARGS=${ARG_ARGS}"
                   -DEXPECTED_EXIT=${expected_exit} "-DSTDOUT_REGEX=${ARG_STDOUT}" "-DSTDERR_REGEX=${ARG_STDERR}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_cli.cmake)
endfunction()

ts_cli_test(help 0 ARGS --help STDOUT "Subcommands:.*info")
ts_cli_test(version 0 ARGS --version STDOUT "^tissue-scan [0-9]+\\.[0-9]+\\.[0-9]+ \\(git ")
ts_cli_test(no_subcommand 2 STDERR "no subcommand given")
ts_cli_test(unknown_subcommand 2 ARGS frobnicate STDERR "unknown subcommand 'frobnicate' \\(available: info, board-emulator\\)")
ts_cli_test(unknown_option 2 ARGS --frobnicate STDERR "frobnicate")
ts_cli_test(unknown_sub_option 2 ARGS info --bogus STDERR "--bogus")
ts_cli_test(info_help 0 ARGS info --help STDOUT "--json")
ts_cli_test(info_table 0 ARGS info STDOUT "servo +1500\\.0")
ts_cli_test(info_json 0 ARGS info --json STDOUT "^{\"board_watchdog_ns\":30000000,.*\"rate_groups\":\\[{[^\n]*}\n$")
