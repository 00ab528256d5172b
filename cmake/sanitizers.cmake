# Sanitizer and fuzzing builds (see docs/ci.md).
#   SAFETYMAP_SANITIZE  "" (default), "address,undefined" or "thread": every target, dependencies
#                       excluded (Debian's libraries are not instrumented). Reports abort.
#   SAFETYMAP_FUZZ      libFuzzer targets in fuzz/ (clang only); project code gets coverage
#                       instrumentation (-fsanitize=fuzzer-no-link) so the fuzzers can see it.
set(SAFETYMAP_SANITIZE "" CACHE STRING "Sanitizers for every target: address,undefined or thread")
option(SAFETYMAP_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)

if(SAFETYMAP_SANITIZE)
  set(allowed "address,undefined" "address" "undefined" "thread")
  if(NOT SAFETYMAP_SANITIZE IN_LIST allowed)
    list(JOIN allowed ", " allowed_text)
    message(FATAL_ERROR "SAFETYMAP_SANITIZE: '${SAFETYMAP_SANITIZE}' is not one of: ${allowed_text}")
  endif()
  # Line tables (-g1) are all that a report's stack needs; full debug info only slows the build.
  add_compile_options(-fsanitize=${SAFETYMAP_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer $<$<CONFIG:RelWithDebInfo>:-g1>)
  add_link_options(-fsanitize=${SAFETYMAP_SANITIZE} -fno-sanitize-recover=all)
endif()

if(SAFETYMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SAFETYMAP_FUZZ needs clang (libFuzzer), not ${CMAKE_CXX_COMPILER_ID} "
                        "${CMAKE_CXX_COMPILER}: configure with -DCMAKE_CXX_COMPILER=clang++ "
                        "-DCMAKE_C_COMPILER=clang")
  endif()
  # The coverage hooks of fuzzer-no-link live in the ASan/UBSan runtimes (the tests link them).
  if(NOT SAFETYMAP_SANITIZE OR SAFETYMAP_SANITIZE STREQUAL "thread")
    message(FATAL_ERROR "SAFETYMAP_FUZZ needs SAFETYMAP_SANITIZE=address,undefined (or address or "
                        "undefined), not '${SAFETYMAP_SANITIZE}'")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
