# Every dependency is a Debian 12 package listed in docker/debian-packages.txt.
# A missing one stops configure with the name of the package to install.
include(FindPkgConfig)

macro(smiled_require found_var package what)
  if(NOT ${found_var})
    message(FATAL_ERROR "smiled needs ${what}: install the Debian package '${package}' "
                        "(scripts/install-deps.sh installs every package listed in "
                        "docker/debian-packages.txt)")
  endif()
endmacro()

# A header-only package: finds <header>, stops configure naming `package` when it is
# missing, and defines the interface target `target` with its folder as a SYSTEM include.
function(smiled_header_only target header package what)
  find_path(_dir ${header} PATH_SUFFIXES ${ARGN})
  if(NOT _dir)
    smiled_require(_dir ${package} "${what}")
  endif()
  add_library(${target} INTERFACE IMPORTED GLOBAL)
  target_include_directories(${target} SYSTEM INTERFACE "${_dir}")
  unset(_dir CACHE)
endfunction()

find_package(Eigen3 3.3 CONFIG QUIET)
smiled_require(Eigen3_FOUND libeigen3-dev "Eigen 3")
find_package(tl-expected CONFIG QUIET)
smiled_require(tl-expected_FOUND libexpected-dev "tl::expected")
find_package(Boost 1.74 QUIET)
smiled_require(Boost_FOUND libboost-math-dev "Boost.Math")
find_package(nanoflann CONFIG QUIET)
smiled_require(nanoflann_FOUND libnanoflann-dev "nanoflann")
find_package(nlohmann_json 3.11 CONFIG QUIET)
smiled_require(nlohmann_json_FOUND nlohmann-json3-dev "nlohmann-json")
find_package(meshoptimizer CONFIG QUIET)
smiled_require(meshoptimizer_FOUND libmeshoptimizer-dev "meshoptimizer")
smiled_header_only(smiled::pcg pcg_random.hpp libpcg-cpp-dev "pcg-cpp")
# LBFGSpp ships no CMake config on Debian: <LBFGSB.h> sits on the default include path.
smiled_header_only(smiled::lbfgspp LBFGSB.h liblbfgspp-dev "LBFGSpp")

if(SMILED_BUILD_SERVER)
  find_package(fmt CONFIG QUIET)
  smiled_require(fmt_FOUND libfmt-dev "fmt")
  find_package(spdlog CONFIG QUIET)
  smiled_require(spdlog_FOUND libspdlog-dev "spdlog")
  find_package(CLI11 CONFIG QUIET)
  smiled_require(CLI11_FOUND libcli11-dev "CLI11")
  find_package(SQLite3 QUIET)
  smiled_require(SQLite3_FOUND libsqlite3-dev "SQLite 3")
  pkg_check_modules(HTTPLIB QUIET IMPORTED_TARGET cpp-httplib)
  smiled_require(HTTPLIB_FOUND libcpp-httplib-dev "cpp-httplib")
  # utfcpp: Debian puts <utf8.h> on the default include path.
  smiled_header_only(smiled::utfcpp utf8.h libutfcpp-dev "utfcpp" utf8cpp)
  smiled_header_only(smiled::date date/date.h libhowardhinnant-date-dev "Howard Hinnant's date")
  # libcrypto's SHA-256 (EVP) for content-addressed rig ids.
  find_package(OpenSSL QUIET)
  smiled_require(OPENSSL_FOUND libssl-dev "OpenSSL (libcrypto)")
  find_package(Threads REQUIRED)
endif()

if(SMILED_BUILD_TESTS)
  find_package(Catch2 2 CONFIG QUIET)
  smiled_require(Catch2_FOUND catch2 "Catch2 2.x")
endif()
if(SMILED_BUILD_BENCH)
  find_package(benchmark CONFIG QUIET)
  smiled_require(benchmark_FOUND libbenchmark-dev "Google Benchmark")
endif()
