# Benchmarks print numbers (ratios against peers measured in the same run); CI runs
# them in a quick mode that checks they still run, never their timings.
find_library(LIBNOISE_LIBRARY noise)
find_path(LIBNOISE_INCLUDE libnoise/noise.h)
if(LIBNOISE_LIBRARY AND LIBNOISE_INCLUDE)
  add_executable(procbake_peers peers.cpp)
  target_include_directories(procbake_peers PRIVATE ${LIBNOISE_INCLUDE})
  target_link_libraries(procbake_peers PRIVATE procbake_engine ${LIBNOISE_LIBRARY})
else()
  message(WARNING "libnoise-dev not found: procbake_peers is not built (scripts/deps.sh installs it)")
endif()

# The threads table's yardstick: two threads that share nothing (bench/threads_ceiling.cpp).
add_executable(procbake_threads_ceiling threads_ceiling.cpp)
find_package(Threads REQUIRED)
target_link_libraries(procbake_threads_ceiling PRIVATE Threads::Threads)
