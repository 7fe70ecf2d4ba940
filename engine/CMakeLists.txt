file(GLOB ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(procbake_engine STATIC ${ENGINE_SOURCES})
target_include_directories(procbake_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# src/ for Highway's foreach_target, which re-includes noise_batch.cpp once per target.
target_include_directories(procbake_engine PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(procbake_engine PUBLIC PROCBAKE_VERSION="${PROJECT_VERSION}")
target_link_libraries(procbake_engine PUBLIC Threads::Threads PRIVATE PkgConfig::OIIO PkgConfig::HWY)
