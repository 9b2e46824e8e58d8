# Writes OUT: a C++ source defining `const char* NAME` as the text of IN.
file(READ ${IN} text)
file(WRITE ${OUT}.tmp "// Generated from ${IN} by embed_file.cmake.\nextern const char* const ${NAME};\nconst char* const ${NAME} = R\"sonomap_text(${text})sonomap_text\";\n")
file(COPY_FILE ${OUT}.tmp ${OUT} ONLY_IF_DIFFERENT)
