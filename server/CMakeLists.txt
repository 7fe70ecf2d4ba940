# The job library (server/job/, target procbake_job): shared by the CLI and the daemon.
add_subdirectory(job)

find_package(ZLIB REQUIRED)  # decode_guard.cpp inflates PNG data early; preview_png.cpp deflates previews
# procbaked: the daemon (issue 3). routes*.cpp and http_guard.cpp are the only files that see
# cpp-httplib (submission.cpp parses uploads without it),
# store.cpp the only one that sees SQLite.
add_library(procbake_service STATIC config.cpp auth.cpp store.cpp queue.cpp problem.cpp submission.cpp
            decode_guard.cpp http_guard.cpp preview_cache.cpp preview_png.cpp huffman_deflate.cpp routes.cpp routes_artifacts.cpp routes_metrics.cpp storage.cpp)
target_include_directories(procbake_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(procbake_service PUBLIC procbake_job spdlog::spdlog PkgConfig::SQLITE3 Threads::Threads
                      PRIVATE PkgConfig::HTTPLIB ZLIB::ZLIB)
add_executable(procbaked main.cpp)
target_link_libraries(procbaked PRIVATE procbake_service)
install(TARGETS procbaked)

# The tuning page at `/` (clients/web, issue 7): embedded at build time, served by routes.cpp.
set(PROCBAKE_WEB_CPP ${CMAKE_CURRENT_BINARY_DIR}/web_files.cpp)
set(PROCBAKE_WEB_DIR ${PROJECT_SOURCE_DIR}/clients/web)
add_custom_command(
  OUTPUT ${PROCBAKE_WEB_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PROCBAKE_WEB_CPP} -DWEB=${PROCBAKE_WEB_DIR}
          -DSAMPLE=${PROJECT_SOURCE_DIR}/scripts/sample/texture.png -P ${PROCBAKE_WEB_DIR}/embed.cmake
  DEPENDS ${PROCBAKE_WEB_DIR}/index.html ${PROCBAKE_WEB_DIR}/app.js ${PROCBAKE_WEB_DIR}/style.css
          ${PROJECT_SOURCE_DIR}/scripts/sample/texture.png ${PROCBAKE_WEB_DIR}/embed.cmake
  COMMENT "Embedding clients/web/")
target_sources(procbake_service PRIVATE static_files.cpp ${PROCBAKE_WEB_CPP})

# The daemon's execution backends (issue 8, docs/cluster.md): in-process and Slurm.
target_sources(procbake_service PRIVATE backend.cpp slurm_backend.cpp)
