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
