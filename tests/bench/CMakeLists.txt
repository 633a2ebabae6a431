# Benchmarks (Google Benchmark). Not part of the test command: they print figures.
# Run them with `cmake --build build/release --target bench` or the binaries directly.
file(GLOB bench_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp")
set(bench_targets)
foreach(src IN LISTS bench_sources)
  get_filename_component(stem "${src}" NAME_WE)
  add_executable(${stem} "${src}")
  target_link_libraries(${stem} PRIVATE smiled_core benchmark::benchmark Boost::headers
                                        nanoflann::nanoflann nlohmann_json::nlohmann_json)
  if(TARGET smiled_server_lib)
    target_link_libraries(${stem} PRIVATE smiled_server_lib)
  endif()
  target_compile_definitions(${stem} PRIVATE SMILED_RIGS_DIR="${SMILED_RIGS_DIR}")
  # tests/ for the fixtures the benchmarks share with the unit tests ("core/sweep_fixture.h").
  target_include_directories(${stem} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/..")
  smiled_target_defaults(${stem})
  list(APPEND bench_targets ${stem})
endforeach()
if(bench_targets)
  add_custom_target(bench DEPENDS ${bench_targets})
endif()
