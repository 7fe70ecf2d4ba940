# Writes the schema into a C++ source as a raw string, so the binary validates
# with exactly the file checked into the repo.
file(READ ${IN} text)
file(WRITE ${OUT} "// Generated from server/job/job.schema.json; do not edit.\n"
  "namespace procbake { extern const char* const kJobSchemaText; "
  "const char* const kJobSchemaText = R\"procbake_schema(${text})procbake_schema\"; }\n")
