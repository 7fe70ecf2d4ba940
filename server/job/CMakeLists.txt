# procbake_job: everything a bake needs outside the engine, shared by the CLI (local bakes,
# tiles) and the daemon: the job file (JSON Schema, validator, JSON ⇄ engine structs), the
# runner and its artifacts and report, the POV-Ray scenes and the sandboxed verify render,
# per-job accuracy, split bakes (tiles). No HTTP, no SQLite. Included as "job/…".
set(PROCBAKE_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/job.schema.json)
set(PROCBAKE_SCHEMA_CPP ${CMAKE_CURRENT_BINARY_DIR}/schema_text.cpp)
add_custom_command(
  OUTPUT ${PROCBAKE_SCHEMA_CPP}
  COMMAND ${CMAKE_COMMAND} -DIN=${PROCBAKE_SCHEMA} -DOUT=${PROCBAKE_SCHEMA_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_schema.cmake
  DEPENDS ${PROCBAKE_SCHEMA} ${CMAKE_CURRENT_SOURCE_DIR}/embed_schema.cmake
  COMMENT "Embedding job.schema.json")

# POV-Ray verification (SPEC §8): the emitter's templates, embedded at build time.
set(PROCBAKE_POV_TEMPLATE_DIR ${PROJECT_SOURCE_DIR}/pov_templates)
set(PROCBAKE_POV_TEMPLATES verify.pov.in verify.ini.in verify_srgb.ini.in showcase.pov.in showcase.ini.in functions.inc.in)
set(PROCBAKE_POV_TEMPLATES_CPP ${CMAKE_CURRENT_BINARY_DIR}/pov_templates_text.cpp)
list(JOIN PROCBAKE_POV_TEMPLATES "," PROCBAKE_POV_TEMPLATE_NAMES)
list(TRANSFORM PROCBAKE_POV_TEMPLATES PREPEND ${PROCBAKE_POV_TEMPLATE_DIR}/ OUTPUT_VARIABLE PROCBAKE_POV_TEMPLATE_PATHS)
add_custom_command(
  OUTPUT ${PROCBAKE_POV_TEMPLATES_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PROCBAKE_POV_TEMPLATES_CPP} -DDIR=${PROCBAKE_POV_TEMPLATE_DIR}
          -DNAMES=${PROCBAKE_POV_TEMPLATE_NAMES} -P ${PROCBAKE_POV_TEMPLATE_DIR}/embed.cmake
  DEPENDS ${PROCBAKE_POV_TEMPLATE_PATHS} ${PROCBAKE_POV_TEMPLATE_DIR}/embed.cmake
  COMMENT "Embedding pov_templates/")

add_library(procbake_job STATIC
  job_spec.cpp job_rules.cpp schema_validate.cpp strict_json.cpp messages.cpp ${PROCBAKE_SCHEMA_CPP}
  durable_file.cpp artifact_stream.cpp report.cpp pov_folder.cpp run_job.cpp
  pov.cpp pov_sdl.cpp pov_template.cpp pov_windows.cpp sandbox.cpp ${PROCBAKE_POV_TEMPLATES_CPP}
  tiles.cpp)
# Clients and the daemon include this library as "job/…".
target_include_directories(procbake_job PUBLIC ${PROJECT_SOURCE_DIR}/server)
target_link_libraries(procbake_job PUBLIC procbake_engine nlohmann_json::nlohmann_json OpenSSL::Crypto
                      PRIVATE PkgConfig::OIIO)
