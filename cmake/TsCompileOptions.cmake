# Compile options for the project's own targets. Third-party headers come in through imported
# targets and are therefore system headers: warnings-as-errors applies to our code only.

set(TS_WARNING_FLAGS
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast -Wcast-align
    -Woverloaded-virtual -Wnull-dereference -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough
    -Wmissing-declarations -Werror)

if(TS_SANITIZE)
  set(TS_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined
                         -fno-omit-frame-pointer)
  add_compile_options(${TS_SANITIZER_FLAGS})
  add_link_options(${TS_SANITIZER_FLAGS})
endif()

if(TS_BUILD_FUZZ)
  # Coverage feedback from every library the fuzz targets reach, not only the targets themselves.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# ts_target_defaults(<target>): warnings as errors and the project's include conventions.
function(ts_target_defaults target)
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    return()
  endif()
  target_compile_options(${target} PRIVATE ${TS_WARNING_FLAGS})
endfunction()
