cmake_minimum_required(VERSION 3.25)

project(lrft
  VERSION 0.1.0
  DESCRIPTION "Reinforcement fine-tuning of vision-language-action policies (LifeLong-RFT)"
  HOMEPAGE_URL "https://lrft.invalid"
  LANGUAGES CXX)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

# Tests, examples and benchmarks are built only when lrft is the top-level project, so that a
# consumer who add_subdirectory()s or FetchContent()s lrft pays for nothing but the headers.
string(COMPARE EQUAL "${CMAKE_SOURCE_DIR}" "${PROJECT_SOURCE_DIR}" LRFT_IS_TOP_LEVEL)
option(LRFT_BUILD_TESTS "Build lrft's tests" ${LRFT_IS_TOP_LEVEL})
option(LRFT_BUILD_EXAMPLES "Build lrft's examples and the lrft command line" ${LRFT_IS_TOP_LEVEL})
option(LRFT_BUILD_BENCHMARKS "Build lrft's benchmarks" ${LRFT_IS_TOP_LEVEL})
option(LRFT_BUILD_PYTHON "Build the Python extension module lrft" ${LRFT_IS_TOP_LEVEL})
option(LRFT_WITH_CERES "Provide lrft::ceres (scale tuning, inverse kinematics); needs Ceres 2.1" ON)
option(LRFT_WITH_OPENMP "Use OpenMP for batch work when it is available" ON)
option(LRFT_INSTALL "Generate lrft's install rules" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
if(LRFT_WITH_CERES)
  find_package(Ceres 2.1 REQUIRED)
endif()
if(LRFT_WITH_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
endif()

# Every header under include/lrft belongs to lrft::lrft, except those that carry the marker
# `// lrft: requires ceres` near the top: they need Ceres and belong to lrft::ceres. Umbrella
# headers never include a Ceres header; lrft/ceres.hpp gathers them.
#
# The umbrellas (include/lrft/*.hpp: lrft.hpp, one per layer, ceres.hpp) form a file set of their
# own, `umbrellas`, which the header checks (CMAKE_VERIFY_INTERFACE_HEADER_SETS) leave out: an
# umbrella only includes headers that are each checked alone, and the ODR test and the packaging
# consumers compile the whole library through lrft/ceres.hpp in every build.
file(GLOB_RECURSE LRFT_ALL_HEADERS CONFIGURE_DEPENDS
  RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}/include" "${CMAKE_CURRENT_SOURCE_DIR}/include/lrft/*.hpp")
set(LRFT_CORE_HEADERS "")
set(LRFT_CORE_UMBRELLAS "")
set(LRFT_CERES_HEADERS "")
foreach(header IN LISTS LRFT_ALL_HEADERS)
  file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/include/${header}" marker
    REGEX "^// lrft: requires ceres" LIMIT_COUNT 1)
  if(header STREQUAL "lrft/ceres.hpp")
    # lrft::ceres's umbrella, below
  elseif(marker)
    list(APPEND LRFT_CERES_HEADERS "include/${header}")
  elseif(header MATCHES "^lrft/[^/]+$")
    list(APPEND LRFT_CORE_UMBRELLAS "include/${header}")
  else()
    list(APPEND LRFT_CORE_HEADERS "include/${header}")
  endif()
endforeach()

add_library(lrft INTERFACE)
add_library(lrft::lrft ALIAS lrft)
target_compile_features(lrft INTERFACE cxx_std_20)
target_sources(lrft INTERFACE
  FILE_SET HEADERS BASE_DIRS "${CMAKE_CURRENT_SOURCE_DIR}/include" FILES ${LRFT_CORE_HEADERS}
  FILE_SET umbrellas TYPE HEADERS BASE_DIRS "${CMAKE_CURRENT_SOURCE_DIR}/include"
    FILES ${LRFT_CORE_UMBRELLAS})
target_link_libraries(lrft INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json)
if(OpenMP_CXX_FOUND)
  target_link_libraries(lrft INTERFACE OpenMP::OpenMP_CXX)
  target_compile_definitions(lrft INTERFACE LRFT_HAVE_OPENMP=1)
endif()
set_target_properties(lrft PROPERTIES EXPORT_NAME lrft INTERFACE_HEADER_SETS_TO_VERIFY HEADERS)

if(LRFT_WITH_CERES)
  add_library(lrft_ceres INTERFACE)
  add_library(lrft::ceres ALIAS lrft_ceres)
  target_sources(lrft_ceres INTERFACE
    FILE_SET HEADERS BASE_DIRS "${CMAKE_CURRENT_SOURCE_DIR}/include" FILES ${LRFT_CERES_HEADERS}
    FILE_SET umbrellas TYPE HEADERS BASE_DIRS "${CMAKE_CURRENT_SOURCE_DIR}/include"
      FILES include/lrft/ceres.hpp)
  target_link_libraries(lrft_ceres INTERFACE lrft Ceres::ceres)
  set_target_properties(lrft_ceres PROPERTIES EXPORT_NAME ceres INTERFACE_HEADER_SETS_TO_VERIFY HEADERS)
endif()

# The code under examples/ (the programs, and the tests, benchmarks and fuzz targets that include
# it) prints doubles with fmt's Dragonbox, header-only (examples/cli/json_double.hpp); the
# library itself needs no fmt.
if(LRFT_BUILD_EXAMPLES OR LRFT_BUILD_TESTS OR LRFT_BUILD_BENCHMARKS)
  find_package(fmt 9 REQUIRED)
endif()

if(LRFT_IS_TOP_LEVEL)
  include(LrftProjectOptions)
  include(CTest)
endif()

if(LRFT_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(LRFT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(fuzz)
endif()
if(LRFT_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(LRFT_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(LRFT_INSTALL)
  set(LRFT_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/lrft")
  set(LRFT_EXPORTED_TARGETS lrft)
  if(LRFT_WITH_CERES)
    list(APPEND LRFT_EXPORTED_TARGETS lrft_ceres)
  endif()
  install(TARGETS ${LRFT_EXPORTED_TARGETS} EXPORT lrftTargets FILE_SET HEADERS FILE_SET umbrellas)
  install(EXPORT lrftTargets NAMESPACE lrft:: DESTINATION "${LRFT_CMAKE_DIR}")
  configure_package_config_file(cmake/lrftConfig.cmake.in
    "${CMAKE_CURRENT_BINARY_DIR}/lrftConfig.cmake" INSTALL_DESTINATION "${LRFT_CMAKE_DIR}")
  # Header-only: the package fits any architecture.
  write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/lrftConfigVersion.cmake"
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/lrftConfig.cmake"
                "${CMAKE_CURRENT_BINARY_DIR}/lrftConfigVersion.cmake"
          DESTINATION "${LRFT_CMAKE_DIR}")
  install(FILES LICENSE DESTINATION "${CMAKE_INSTALL_DATADIR}/doc/lrft")
endif()
