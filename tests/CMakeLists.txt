find_package(Catch2 REQUIRED)

# One Catch2 main, compiled once and shared by every test executable.
add_library(procbake_catch_main STATIC catch_main.cpp)
target_link_libraries(procbake_catch_main PUBLIC Catch2::Catch2)

set(PROCBAKE_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR})

function(procbake_test_exe name)
  file(GLOB srcs CONFIGURE_DEPENDS ${ARGN})
  add_executable(${name} ${srcs})
  target_link_libraries(${name} PRIVATE procbake_catch_main procbake_engine PkgConfig::OIIO)
  target_compile_definitions(${name} PRIVATE
    PROCBAKE_TEST_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    PROCBAKE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PROCBAKE_CLI="$<TARGET_FILE:procbake>")
endfunction()

procbake_test_exe(engine_tests ${CMAKE_CURRENT_SOURCE_DIR}/engine/*_test.cpp)
add_test(NAME engine COMMAND engine_tests --reporter compact)

procbake_test_exe(jobspec_tests ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cpp)
target_link_libraries(jobspec_tests PRIVATE procbake_jobspec)
add_test(NAME jobspec COMMAND jobspec_tests --reporter compact)

find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME perlin_reference
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/perlin_reference_test.py $<TARGET_FILE:procbake>)
add_test(NAME cli_e2e
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_test.py $<TARGET_FILE:procbake> ${PROJECT_SOURCE_DIR})

procbake_test_exe(stability_tests ${CMAKE_CURRENT_SOURCE_DIR}/stability/*_test.cpp)
target_link_libraries(stability_tests PRIVATE procbake_jobspec)
add_test(NAME stability COMMAND stability_tests --reporter compact)
