# sonomap_common: geometry, time, occupancy grid, map I/O, JSON reading, status,
# output files, logging, settings. No protobuf (the wire form of these types is in wire/).
add_library(sonomap_common STATIC
  occupancy_grid.cpp
  map_io.cpp
  cli.cpp
  sha256.cpp
  host_port.cpp
  fftw_planner.cpp
  json_reader.cpp
  json_text.cpp
  status.cpp
  output_file.cpp
  log.cpp
  settings.cpp
)
sonomap_expose(sonomap_common common)
target_include_directories(sonomap_common PUBLIC ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(sonomap_common
  PUBLIC Eigen3::Eigen Boost::json
  PRIVATE OpenCV::core OpenCV::imgcodecs OpenCV::imgproc)

# The one translation unit that compiles Boost.Asio and Boost.Beast, linked by
# the networking folders only (robot_agent/uplink, server/net).
add_library(sonomap_beast STATIC beast/beast_src.cpp beast/tls_context.cpp beast/web_socket.cpp beast/maybe_tls_stream.cpp)
sonomap_expose(sonomap_beast common/beast)
target_compile_definitions(sonomap_beast PUBLIC BOOST_BEAST_SEPARATE_COMPILATION BOOST_ASIO_SEPARATE_COMPILATION)
target_link_libraries(sonomap_beast PUBLIC Boost::boost Threads::Threads OpenSSL::SSL OpenSSL::Crypto sonomap_common)

# The one SQLite wrapper, for the server's storage and the agent's spool.
add_library(sonomap_sqlite STATIC sqlite/sqlite.cpp)
sonomap_expose(sonomap_sqlite common/sqlite)
target_link_libraries(sonomap_sqlite PUBLIC SQLite::SQLite3 sonomap_common)
