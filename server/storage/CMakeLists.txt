# sonomap_storage: SQLite repository, the migration runner and the sessions' archives. The SQL files
# of migrations/ are embedded at build time (embed_migrations.cmake).
file(GLOB SONOMAP_MIGRATION_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/migrations/*.sql)
set(embedded ${CMAKE_CURRENT_BINARY_DIR}/migrations_embedded.cpp)
add_custom_command(
  OUTPUT ${embedded}
  COMMAND ${CMAKE_COMMAND} -DMIGRATIONS_DIR=${PROJECT_SOURCE_DIR}/migrations -DOUT=${embedded}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_migrations.cmake
  DEPENDS ${SONOMAP_MIGRATION_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_migrations.cmake
  COMMENT "Embedding migrations/")
add_library(sonomap_storage STATIC database.cpp repository.cpp database_lock.cpp session_archive.cpp ${embedded})
sonomap_expose(sonomap_storage server/storage)
target_link_libraries(sonomap_storage PUBLIC sonomap_common sonomap_wire sonomap_sqlite PRIVATE PkgConfig::ZSTD)
