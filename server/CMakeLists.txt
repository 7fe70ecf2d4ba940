# The job-spec library: JSON ⇄ engine structs, the job schema, artifact writing.
# The only code besides routes.* that sees JSON; used by the CLI and the daemon.
set(PROCBAKE_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/job.schema.json)
set(PROCBAKE_SCHEMA_CPP ${CMAKE_CURRENT_BINARY_DIR}/schema_text.cpp)
add_custom_command(
  OUTPUT ${PROCBAKE_SCHEMA_CPP}
  COMMAND ${CMAKE_COMMAND} -DIN=${PROCBAKE_SCHEMA} -DOUT=${PROCBAKE_SCHEMA_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_schema.cmake
  DEPENDS ${PROCBAKE_SCHEMA} ${CMAKE_CURRENT_SOURCE_DIR}/embed_schema.cmake
  COMMENT "Embedding job.schema.json")
add_library(procbake_jobspec STATIC
  job_spec.cpp schema_validate.cpp artifacts.cpp ${PROCBAKE_SCHEMA_CPP})
target_include_directories(procbake_jobspec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(procbake_jobspec PUBLIC procbake_engine nlohmann_json::nlohmann_json OpenSSL::Crypto)

# procbaked: the daemon (issue 3). routes.cpp is the only file that sees cpp-httplib,
# store.cpp the only one that sees SQLite.
add_library(procbake_service STATIC config.cpp auth.cpp store.cpp queue.cpp routes.cpp)
target_include_directories(procbake_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(procbake_service PUBLIC procbake_jobspec spdlog::spdlog PkgConfig::SQLITE3 Threads::Threads
                      PRIVATE PkgConfig::HTTPLIB)
add_executable(procbaked main.cpp)
target_link_libraries(procbaked PRIVATE procbake_service)
install(TARGETS procbaked)

# POV-Ray verification (SPEC §8): the emitter, its embedded templates, the sandbox.
set(PROCBAKE_POV_TEMPLATE_DIR ${PROJECT_SOURCE_DIR}/pov_templates)
set(PROCBAKE_POV_TEMPLATES verify.pov.in verify.ini.in verify_srgb.ini.in showcase.pov.in showcase.ini.in)
set(PROCBAKE_POV_TEMPLATES_CPP ${CMAKE_CURRENT_BINARY_DIR}/pov_templates_text.cpp)
list(JOIN PROCBAKE_POV_TEMPLATES "," PROCBAKE_POV_TEMPLATE_NAMES)
list(TRANSFORM PROCBAKE_POV_TEMPLATES PREPEND ${PROCBAKE_POV_TEMPLATE_DIR}/ OUTPUT_VARIABLE PROCBAKE_POV_TEMPLATE_PATHS)
add_custom_command(
  OUTPUT ${PROCBAKE_POV_TEMPLATES_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PROCBAKE_POV_TEMPLATES_CPP} -DDIR=${PROCBAKE_POV_TEMPLATE_DIR}
          -DNAMES=${PROCBAKE_POV_TEMPLATE_NAMES} -P ${PROCBAKE_POV_TEMPLATE_DIR}/embed.cmake
  DEPENDS ${PROCBAKE_POV_TEMPLATE_PATHS} ${PROCBAKE_POV_TEMPLATE_DIR}/embed.cmake
  COMMENT "Embedding pov_templates/")
target_sources(procbake_jobspec PRIVATE pov.cpp sandbox.cpp ${PROCBAKE_POV_TEMPLATES_CPP})

# Accuracy per job and error budgets (issue 5): report.json "accuracy" and "quality".
target_sources(procbake_jobspec PRIVATE accuracy.cpp)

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

# Split bakes (issue 8, docs/cluster.md): the tile protocol and the streamed assembly
# (tiles.cpp, linked by the CLI's bake-tile), and the daemon's execution backends.
target_sources(procbake_jobspec PRIVATE tiles.cpp)
target_link_libraries(procbake_jobspec PRIVATE PkgConfig::OIIO)
target_sources(procbake_service PRIVATE backend.cpp slurm_backend.cpp)
