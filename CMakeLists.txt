cmake_minimum_required(VERSION 3.25)
project(procbake VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")

# Bit-exact results (Perlin's reference, thread/tile independence) need IEEE
# evaluation in source order: no fused multiply-add contraction, no fast-math.
add_compile_options(-Wall -Wextra -ffp-contract=off -fno-fast-math)

find_package(PkgConfig REQUIRED)
# OpenImageIO through pkg-config: Debian's CMake config names /usr/include/opencv4,
# which exists only with libopencv-dev installed.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
find_package(nlohmann_json REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
# Google Highway (Debian libhwy-dev 1.0.3): SIMD noise with runtime dispatch.
pkg_check_modules(HWY REQUIRED IMPORTED_TARGET libhwy)

add_subdirectory(engine)
add_subdirectory(server)
add_subdirectory(clients/cli)
add_subdirectory(bench)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()

# Regenerates scripts/sample/ (checked in): `cmake --build build --target procbake_make_sample`
add_executable(procbake_make_sample EXCLUDE_FROM_ALL scripts/make_sample.cpp)
target_link_libraries(procbake_make_sample PRIVATE procbake_engine)
