# fuzz/: libFuzzer targets (SAFETYMAP_FUZZ, clang only; see docs/ci.md).
#   urdf_fuzzer     bytes -> load_urdf_string with default options
#   request_fuzzer  first byte picks a safetymap.v1 request message, the rest is that protobuf,
#                   handled by server::Handlers over an in-memory store
# Seeds: corpus/<target>/ (corpus/requests is made from seeds/*.txtpb by make_request_corpus.sh).
# ctest replays every corpus file once, so a crash once saved there stays a test case.
function(safetymap_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  safetymap_warnings(${name})
endfunction()

safetymap_fuzzer(urdf_fuzzer safetymap_model)
safetymap_fuzzer(request_fuzzer safetymap_server)

if(SAFETYMAP_BUILD_TESTS)
  # -runs=0: execute every file of the corpus once, then stop.
  add_test(NAME fuzz_corpus_urdf COMMAND urdf_fuzzer -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/urdf)
  add_test(NAME fuzz_corpus_requests
           COMMAND request_fuzzer -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/requests)
  set_tests_properties(fuzz_corpus_urdf fuzz_corpus_requests PROPERTIES TIMEOUT 300 LABELS fuzz
                       ENVIRONMENT "LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/cmake/lsan.supp:print_suppressions=0")
endif()
