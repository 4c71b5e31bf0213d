# lrft's tests. The tree mirrors include/lrft: tests/<layer>/<thing>_test.cpp. Every layer
# folder becomes one GoogleTest binary per kind of test, found by file name:
#   <thing>_test.cpp             lrft_<layer>_tests            label <layer>
#   <thing>_reference_test.cpp   lrft_<layer>_reference_tests  label <layer>-reference
#   <thing>_slow_test.cpp        lrft_<layer>_slow_tests       label <layer>-slow
#   <thing>_native_test.cpp      lrft_<layer>_native_tests     label <layer>-native
#   <thing>_program_test.cpp     lrft_<layer>_program_tests    label <layer>-program
# and, in a layer with native tests, the reference tests once more with -march=native
# (lrft_<layer>_reference_native_tests, label <layer>-reference-native), so that its
# compile-time SIMD paths are compared with the reference implementations themselves, not only
# with the plain code paths.
# Reference tests compare against the real reference implementations (scipy/numpy through
# /usr/bin/python3, Hugging Face tokenizers from npm); slow tests are left out of the default
# run of scripts/test (scripts/test --slow runs them). Native tests are compiled with
# -march=native in every preset, for code whose instruction sets the compiler's flags choose
# (the GRPO loss's Eigen packets), so that it is tested on the build machine's widest ones as
# well as on the preset's. Kernels chosen at run time (lrft/core/cpu.hpp) need no such build:
# their tests run every path the machine has (tests/support/isa.hpp). Program tests run an
# example program (lrft, lrft_trainer) as a user does, as a child process, and link none of it:
# they are built with the programs (LRFT_BUILD_EXAMPLES; not in the asan preset, which builds no
# programs, so nothing there would be sanitized but the test's own process handling).
#
# The presets build each binary as a unity build (up to 16 test files per translation unit, LRFT_UNITY),
# so file-local helpers of two test files of one layer must not share a name, even inside
# anonymous namespaces, and shared helpers live in lrft::testing_support alone (a second
# testing_support namespace nested in a layer's namespace hides it there).

find_package(GTest REQUIRED)
include(LrftTestSuites)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native LRFT_HAVE_MARCH_NATIVE)

set(LRFT_PYTHON "/usr/bin/python3" CACHE FILEPATH "The Python with numpy and scipy for reference tests")
# scripts/test --asan leaves the slow binaries out unless --slow asks for them (no run would use them).
option(LRFT_BUILD_SLOW_TESTS "Build the tests labelled slow" ON)

# Hugging Face tokenizers (the npm package, the official binding of the Rust library) for the
# tokenizer's differential tests, installed into the build tree from tests/reference/package.json.
set(LRFT_NODE_DIR "${CMAKE_BINARY_DIR}/reference-node")
find_program(LRFT_NODE node)
find_program(LRFT_NPM npm)
if(NOT EXISTS "${LRFT_NODE_DIR}/node_modules/tokenizers/package.json")
  if(LRFT_NPM)
    message(STATUS "lrft: installing the npm package 'tokenizers' into ${LRFT_NODE_DIR}")
    file(MAKE_DIRECTORY "${LRFT_NODE_DIR}")
    file(COPY "${CMAKE_CURRENT_SOURCE_DIR}/reference/package.json" DESTINATION "${LRFT_NODE_DIR}")
    execute_process(COMMAND "${LRFT_NPM}" install --no-audit --no-fund --silent
                    WORKING_DIRECTORY "${LRFT_NODE_DIR}" RESULT_VARIABLE npm_result)
    if(NOT npm_result EQUAL 0)
      message(WARNING "lrft: npm install failed; the tokenizer's reference tests will fail")
    endif()
  else()
    message(WARNING "lrft: npm not found; the tokenizer's reference tests will fail")
  endif()
endif()

# Whether the programs that need Ceres were built (LRFT_WITH_CERES in the file below: ON or OFF,
# whatever spelling configured the option).
if(TARGET lrft::ceres)
  set(lrft_tests_with_ceres ON)
else()
  set(lrft_tests_with_ceres OFF)
endif()

# Where the tests find data/, Python, node and the example programs (lrft, lrft_trainer): read at run time from this file beside the test
# binaries (tests/support/paths.hpp), not compiled in, so that no compile command names this
# checkout's folders and ccache can serve one clone's objects to another.
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/lrft_test_paths.txt" CONTENT [[
LRFT_DATA_DIR=${PROJECT_SOURCE_DIR}/data
LRFT_PYTHON=${LRFT_PYTHON}
LRFT_NODE=${LRFT_NODE}
LRFT_NODE_MODULES=${LRFT_NODE_DIR}/node_modules
LRFT_BIN_DIR=${CMAKE_BINARY_DIR}/bin
LRFT_WITH_CERES=${lrft_tests_with_ceres}
]])

# The asan preset compiles at -O0, which halves the compile of most test units against -O1
# (lrft_rl_tests: 70 s of CPU instead of 148 s) at little cost to their run (lrft_rl_tests: 11 s
# of CPU instead of 1 s, against the 160 s that ctest's one process per test spends starting
# them). The layers whose tests do heavy numeric work keep -O1 under the sanitizers: the
# examples' tests train small policies (at -O0 they ran more than 3 times longer, over 187 s of
# CPU against 62 s), the tokenizer's fit scales with Ceres and train vocabularies, and the sim's
# solve inverse kinematics and run the scripted expert on every task.
set(LRFT_SANITIZE_O1_LAYERS examples sim tokenizer CACHE STRING
    "Test layers compiled at -O1 when LRFT_SANITIZE is set (the asan preset's others: -O0)")

function(lrft_add_test_binary name layer kind sources)
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE lrft::lrft fmt::fmt-header-only GTest::gtest GTest::gmock
                                        GTest::gtest_main)
  if(TARGET lrft::ceres)
    target_link_libraries(${name} PRIVATE lrft::ceres)
  endif()
  target_include_directories(${name} PRIVATE "${PROJECT_SOURCE_DIR}/tests" "${PROJECT_SOURCE_DIR}/examples")
  lrft_project_target(${name})
  if(LRFT_SANITIZE AND layer IN_LIST LRFT_SANITIZE_O1_LAYERS)
    target_compile_options(${name} PRIVATE -O1)
  endif()
  if(kind MATCHES "native$" AND LRFT_HAVE_MARCH_NATIVE)
    lrft_native_target(${name})
  endif()
  # One label per binary: the layer, or <layer>-<kind>, so that `ctest -L tokenizer` selects a
  # whole layer and `-L reference` or `-LE slow` a kind. One ctest test per test suite
  # (cmake/LrftTestSuites.cmake): `ctest -R rl/GrpoLoss` runs a suite, and one test is run with
  # the binary's --gtest_filter.
  set(label ${layer})
  if(NOT kind STREQUAL "unit")
    set(label ${layer}-${kind})
  endif()
  set(prefix "${layer}/")
  if(kind STREQUAL "reference-native")
    set(prefix "${layer}/native/")  # the same suite names as the reference binary's
  endif()
  lrft_add_test_suites(${name} PREFIX "${prefix}" LABELS "${label}" DISCOVERY_TIMEOUT 120)
endfunction()

lrft_folders(layers "${CMAKE_CURRENT_SOURCE_DIR}")
foreach(layer IN LISTS layers)
  file(GLOB_RECURSE all_tests CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*_test.cpp")
  set(unit_tests "")
  set(reference_tests "")
  set(slow_tests "")
  set(native_tests "")
  set(program_tests "")
  foreach(source IN LISTS all_tests)
    if(source MATCHES "_reference_test\\.cpp$")
      list(APPEND reference_tests "${source}")
    elseif(source MATCHES "_slow_test\\.cpp$")
      list(APPEND slow_tests "${source}")
    elseif(source MATCHES "_native_test\\.cpp$")
      list(APPEND native_tests "${source}")
    elseif(source MATCHES "_program_test\\.cpp$")
      list(APPEND program_tests "${source}")
    else()
      list(APPEND unit_tests "${source}")
    endif()
  endforeach()
  if(unit_tests)
    lrft_add_test_binary(lrft_${layer}_tests ${layer} unit "${unit_tests}")
  endif()
  if(reference_tests)
    lrft_add_test_binary(lrft_${layer}_reference_tests ${layer} reference "${reference_tests}")
    if(native_tests)
      lrft_add_test_binary(lrft_${layer}_reference_native_tests ${layer} reference-native "${reference_tests}")
    endif()
  endif()
  if(slow_tests AND LRFT_BUILD_SLOW_TESTS)
    lrft_add_test_binary(lrft_${layer}_slow_tests ${layer} slow "${slow_tests}")
  endif()
  if(native_tests)
    lrft_add_test_binary(lrft_${layer}_native_tests ${layer} native "${native_tests}")
  endif()
  if(program_tests AND LRFT_BUILD_EXAMPLES)
    lrft_add_test_binary(lrft_${layer}_program_tests ${layer} program "${program_tests}")
    add_dependencies(lrft_${layer}_program_tests lrft_cli lrft_trainer)
  endif()
endforeach()

# Where Ceres is found, the tokenizer's tests compile `lrft fit` (tokenizer/cli_test.cpp) as
# lrft-ceres does, scale tuning in the process (examples/cli/fit_command.hpp): the whole binary,
# so that every file of it sees the command line's headers alike.
if(TARGET lrft::ceres AND TARGET lrft_tokenizer_tests)
  target_compile_definitions(lrft_tokenizer_tests PRIVATE LRFT_CLI_WITH_CERES=1)
endif()

# It checks what a translation unit that includes process_reward.hpp without fast_decoder.hpp
# gets, so no unity batch may hand it another test file's includes.
set_source_files_properties(reward/reward_decode_test.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

# Compile-time checks: concept conformance (types that must and must not model each concept).
file(GLOB static_checks CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/static/*.cpp")
if(static_checks)
  add_library(lrft_static_checks OBJECT ${static_checks})
  target_link_libraries(lrft_static_checks PRIVATE lrft::lrft)
  lrft_project_target(lrft_static_checks)
endif()

# One-definition-rule check: the whole library included in two translation units of one program.
add_executable(lrft_odr_test odr/first.cpp odr/second.cpp odr/main.cpp)
target_link_libraries(lrft_odr_test PRIVATE lrft::lrft)
if(TARGET lrft::ceres)
  target_link_libraries(lrft_odr_test PRIVATE lrft::ceres)
  target_compile_definitions(lrft_odr_test PRIVATE LRFT_ODR_WITH_CERES=1)
endif()
lrft_project_target(lrft_odr_test)
set_target_properties(lrft_odr_test PROPERTIES UNITY_BUILD OFF)  # its point is two translation units
add_test(NAME odr.two_translation_units COMMAND lrft_odr_test)
set_tests_properties(odr.two_translation_units PROPERTIES LABELS "packaging")

# Consumers: a tiny project built against lrft installed, added as a subdirectory, and fetched
# with FetchContent; each is configured, built and run from scratch, through the build's compiler
# launcher (ccache), so that the subdirectory and FetchContent consumers, which compile the same
# command, compile it once, and a later run none. Not under sanitizers.
if(NOT LRFT_SANITIZE)
  # The launcher may be a list (a timing wrapper in front of ccache): one argument of add_test.
  string(REPLACE ";" "$<SEMICOLON>" launcher "${CMAKE_CXX_COMPILER_LAUNCHER}")
  foreach(mode IN ITEMS install subdirectory fetchcontent)
    add_test(NAME packaging.consume_${mode}
      COMMAND "${CMAKE_COMMAND}"
        -DLRFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}
        -DMODE=${mode}
        -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumers/${mode}
        -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
        "-DCOMPILER_LAUNCHER=${launcher}"
        -P "${CMAKE_CURRENT_SOURCE_DIR}/packaging/run_consumer.cmake")
    set_tests_properties(packaging.consume_${mode} PROPERTIES LABELS "packaging" TIMEOUT 600)
  endforeach()
endif()
