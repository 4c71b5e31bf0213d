# Google Benchmark microbenchmarks, one binary per layer: benchmarks/<layer>/*_benchmark.cpp ->
# lrft_<layer>_benchmarks. Comparison scripts against the reference implementations live in
# benchmarks/compare/. Build with the `bench` preset (Release, -march=native).
find_package(benchmark REQUIRED)

lrft_folders(layers "${CMAKE_CURRENT_SOURCE_DIR}")
foreach(layer IN LISTS layers)
  file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*_benchmark.cpp")
  if(NOT sources)
    continue()
  endif()
  add_executable(lrft_${layer}_benchmarks ${sources})
  set_target_properties(lrft_${layer}_benchmarks PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")
  target_include_directories(lrft_${layer}_benchmarks PRIVATE "${PROJECT_SOURCE_DIR}/benchmarks")
  target_include_directories(lrft_${layer}_benchmarks PRIVATE "${PROJECT_SOURCE_DIR}/examples")
  # tests/support: the chunk generators, toy rewards and policy views the tests share.
  target_include_directories(lrft_${layer}_benchmarks PRIVATE "${PROJECT_SOURCE_DIR}/tests")
  target_link_libraries(lrft_${layer}_benchmarks PRIVATE lrft::lrft fmt::fmt-header-only
                        benchmark::benchmark benchmark::benchmark_main)
  if(TARGET lrft::ceres)
    target_link_libraries(lrft_${layer}_benchmarks PRIVATE lrft::ceres)
  endif()
  lrft_project_target(lrft_${layer}_benchmarks)
endforeach()
