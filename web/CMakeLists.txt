# The browser viewer: TypeScript built by Vite into ${PROJECT_BINARY_DIR}/web,
# which sonomap-server serves by default (its --web). npm installs the locked
# packages (package-lock.json) into web/node_modules once, and again only
# when the lock file changes.
find_program(SONOMAP_NPM npm)
find_program(SONOMAP_PROTOC protoc)
if(NOT SONOMAP_NPM OR NOT SONOMAP_PROTOC)
  message(FATAL_ERROR "the viewer needs npm and protoc (deploy/install-deps.sh installs them); "
                      "configure with -DSONOMAP_WEB=OFF to build without it")
endif()
# Not recursive: src/gen/ is the build's own output (scripts/gen-proto.mjs),
# and a glob that saw it appear would re-run CMake at the next build of the
# tree (the layout tests' builds, two at once, then raced each other's
# regeneration and failed).
file(GLOB web_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.ts ${CMAKE_CURRENT_SOURCE_DIR}/src/*.css)
set(installed ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/.package-lock.json)
add_custom_command(OUTPUT ${installed}
  COMMAND ${SONOMAP_NPM} ci --no-audit --no-fund --loglevel=error
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "npm ci: the viewer's packages")
add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/web/index.html
  COMMAND ${SONOMAP_NPM} run --silent build -- --outDir ${PROJECT_BINARY_DIR}/web --emptyOutDir --logLevel warn
  DEPENDS ${installed} ${web_sources} index.html vite.config.ts tsconfig.json scripts/gen-proto.mjs
          ${PROJECT_SOURCE_DIR}/proto/sonomap/v1/geometry.proto ${PROJECT_SOURCE_DIR}/proto/sonomap/v1/map.proto
          ${PROJECT_SOURCE_DIR}/proto/sonomap/v1/viewer.proto
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "vite build: the viewer")
add_custom_target(sonomap_web ALL DEPENDS ${PROJECT_BINARY_DIR}/web/index.html)
