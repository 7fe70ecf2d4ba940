add_executable(procbake main.cpp)
target_link_libraries(procbake PRIVATE procbake_jobspec)
install(TARGETS procbake)
