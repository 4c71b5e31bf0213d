# The corpus replay: every fuzz target (fuzz/*_fuzzer.cpp) linked into one program that runs
# each over its committed seed corpus fuzz/corpus/<target>/, registered as the ctest test
# lrft_fuzz_replay, so that a regression on a known input fails the suite (the asan preset turns
# it on, and runs it under AddressSanitizer + UBSan). scripts/fuzz builds the same sources with
# libFuzzer instead, one program per target.
option(LRFT_FUZZ_REPLAY "Build the fuzz targets' corpus replay test (lrft_fuzz_replay)" OFF)
if(NOT LRFT_FUZZ_REPLAY)
  return()
endif()

file(GLOB LRFT_FUZZ_TARGETS CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*_fuzzer.cpp")
add_executable(lrft_fuzz_replay replay_main.cpp ${LRFT_FUZZ_TARGETS})
target_compile_definitions(lrft_fuzz_replay PRIVATE LRFT_FUZZ_REPLAY=1)
# The command line's, the trainer's and the policy's readers are included from examples/.
target_include_directories(lrft_fuzz_replay PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}"
                                                   "${PROJECT_SOURCE_DIR}/examples")
target_link_libraries(lrft_fuzz_replay PRIVATE lrft::lrft fmt::fmt-header-only)
lrft_project_target(lrft_fuzz_replay)
add_test(NAME lrft_fuzz_replay
         COMMAND lrft_fuzz_replay "${CMAKE_CURRENT_SOURCE_DIR}/corpus")
set_tests_properties(lrft_fuzz_replay PROPERTIES LABELS fuzz)
