cmake_minimum_required(VERSION 3.25)
project(smiled VERSION 0.1.0 DESCRIPTION "Data-driven variation for virtual facial expressions"
        LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SMILED_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SMILED_BUILD_SERVER "Build the server library and the smiled executable" ON)
option(SMILED_BUILD_TESTS "Build the tests" ON)
option(SMILED_BUILD_BENCH "Build the benchmarks" ON)
option(SMILED_BUILD_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
set(SMILED_RIGS_DIR "${CMAKE_SOURCE_DIR}/../shared/rigs" CACHE PATH
    "Folder with the shared test rigs (facecap.glb, facecap.rig.json); tests skip when absent")

# -Werror when CI is set in the environment (STYLE.md: warn hard, fail in CI).
if(DEFINED ENV{CI} AND NOT "$ENV{CI}" STREQUAL "" AND NOT "$ENV{CI}" STREQUAL "false")
  set(SMILED_WERROR_DEFAULT ON)
else()
  set(SMILED_WERROR_DEFAULT OFF)
endif()
option(SMILED_WERROR "Treat warnings as errors" ${SMILED_WERROR_DEFAULT})

list(APPEND CMAKE_MODULE_PATH "${CMAKE_SOURCE_DIR}/cmake")
include(SmiledDependencies)
include(SmiledWarnings)

add_subdirectory(core)
if(SMILED_BUILD_SERVER)
  add_subdirectory(server)
endif()
if(SMILED_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
