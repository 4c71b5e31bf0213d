# A minimal project that uses lrft the way a user's VLA code would. LRFT_CONSUME_MODE picks how
# it finds lrft: install (find_package), subdirectory, or fetchcontent.
cmake_minimum_required(VERSION 3.25)
project(lrft_consumer LANGUAGES CXX)

if(LRFT_CONSUME_MODE STREQUAL "install")
  find_package(lrft CONFIG REQUIRED COMPONENTS ceres)
elseif(LRFT_CONSUME_MODE STREQUAL "subdirectory")
  add_subdirectory("${LRFT_SOURCE_DIR}" lrft)
elseif(LRFT_CONSUME_MODE STREQUAL "fetchcontent")
  include(FetchContent)
  FetchContent_Declare(lrft SOURCE_DIR "${LRFT_SOURCE_DIR}")
  FetchContent_MakeAvailable(lrft)
else()
  message(FATAL_ERROR "LRFT_CONSUME_MODE must be install, subdirectory or fetchcontent")
endif()

foreach(option LRFT_BUILD_TESTS LRFT_BUILD_EXAMPLES LRFT_BUILD_BENCHMARKS)
  if(${option})
    message(FATAL_ERROR "${option} is on in a consuming project; it must default to off")
  endif()
endforeach()

add_executable(lrft_consumer main.cpp)
target_link_libraries(lrft_consumer PRIVATE lrft::lrft lrft::ceres)
