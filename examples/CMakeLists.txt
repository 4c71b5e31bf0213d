# Programs a user runs: the `lrft` command line and the examples that wire the layers together.

# The `lrft` command line: examples/cli/main.cpp dispatches to subcommands, each defined in its
# own examples/cli/<name>_command.hpp and registered by its <name>_command.cpp (see
# examples/cli/command.hpp). `lrft` links no Ceres, so that it starts faster (about 10 ms a run
# instead of 17); where Ceres is found, `lrft-ceres` beside it is the `fit` command built with
# it, which `lrft fit --tune-scales` runs in its place (examples/cli/companion.hpp).
file(GLOB LRFT_CLI_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp")
add_executable(lrft_cli ${LRFT_CLI_SOURCES})
set_target_properties(lrft_cli PROPERTIES OUTPUT_NAME lrft RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")
target_include_directories(lrft_cli PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(lrft_cli PRIVATE lrft::lrft fmt::fmt-header-only)
lrft_project_target(lrft_cli)
if(TARGET lrft::ceres)
  add_executable(lrft_cli_ceres cli/main.cpp cli/fit_command.cpp)
  set_target_properties(lrft_cli_ceres PROPERTIES OUTPUT_NAME lrft-ceres RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")
  target_include_directories(lrft_cli_ceres PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  target_link_libraries(lrft_cli_ceres PRIVATE lrft::ceres fmt::fmt-header-only)
  target_compile_definitions(lrft_cli_ceres PRIVATE LRFT_CLI_WITH_CERES=1)
  lrft_project_target(lrft_cli_ceres)
  target_compile_definitions(lrft_cli PRIVATE LRFT_CLI_CERES_COMPANION="lrft-ceres")
  add_dependencies(lrft_cli lrft_cli_ceres)  # building lrft builds what it hands work to
endif()

# Every other folder of examples/ is one program named after it (lrft_<folder>).
lrft_folders(programs "${CMAKE_CURRENT_SOURCE_DIR}")
foreach(name IN LISTS programs)
  if(name STREQUAL "cli")
    continue()
  endif()
  file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp")
  if(NOT sources)
    continue()
  endif()
  add_executable(lrft_${name} ${sources})
  set_target_properties(lrft_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")
  target_include_directories(lrft_${name} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  target_link_libraries(lrft_${name} PRIVATE lrft::lrft fmt::fmt-header-only)
  if(TARGET lrft::ceres)
    target_link_libraries(lrft_${name} PRIVATE lrft::ceres)
  endif()
  lrft_project_target(lrft_${name})
endforeach()
