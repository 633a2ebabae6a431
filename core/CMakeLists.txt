# smiled_core: the numerical library. No HTTP, no SQL, no JSON in its interfaces.
file(GLOB SMILED_CORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(smiled_core STATIC ${SMILED_CORE_SOURCES})
target_include_directories(smiled_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include"
                                       PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")
# Public: types that appear in core's headers.
target_link_libraries(smiled_core PUBLIC Eigen3::Eigen tl::expected smiled::pcg
                                  PRIVATE Boost::headers nanoflann::nanoflann smiled::lbfgspp
                                          nlohmann_json::nlohmann_json
                                          meshoptimizer::meshoptimizer)
target_compile_definitions(smiled_core PUBLIC SMILED_VERSION="${PROJECT_VERSION}")
smiled_target_defaults(smiled_core)
