# Embeds the POV-Ray scene templates (pov_templates/*.in) into a C++ source, so the
# emitter works without the source tree. Usage:
#   cmake -DOUT=file.cpp -DDIR=pov_templates -DNAMES=verify.pov.in,verify.ini.in,... -P embed.cmake
set(text "// Generated from pov_templates/ by embed.cmake. Do not edit.\n")
string(APPEND text "#include <string_view>\n\nnamespace procbake {\n\n")
string(APPEND text "std::string_view pov_template_source(std::string_view name)\n{\n")
string(REPLACE "," ";" names "${NAMES}")
foreach(name IN LISTS names)
  file(READ ${DIR}/${name} body)
  string(FIND "${body}" ")pbtpl\"" clash)
  if(NOT clash EQUAL -1)
    message(FATAL_ERROR "${name} contains the raw-string delimiter")
  endif()
  string(APPEND text "    if (name == \"${name}\")\n        return R\"pbtpl(${body})pbtpl\";\n")
endforeach()
string(APPEND text "    return {};\n}\n\n}  // namespace procbake\n")
file(WRITE ${OUT}.tmp "${text}")
file(COPY_FILE ${OUT}.tmp ${OUT} ONLY_IF_DIFFERENT)
