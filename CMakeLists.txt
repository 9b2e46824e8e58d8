cmake_minimum_required(VERSION 3.25)
project(sonomap VERSION 0.1.0 LANGUAGES CXX)

# Layout and dependency rules: README.md ("Layout").
# Each folder is one library target; a target links only what its row of the
# layout table allows, so a forbidden include fails to build.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithAsserts CACHE STRING "Build type" FORCE)
endif()
# Release speed with assert() kept on: the default build for tests and demos.
# A user's -DCMAKE_CXX_FLAGS_RELWITHASSERTS=... stays; an empty value does
# not, since project() makes the entry, empty, for the build type it is
# given, and a plain cache default then never applies: every fresh build
# (CI's) was -O0.
if(NOT CMAKE_CXX_FLAGS_RELWITHASSERTS)
  set(CMAKE_CXX_FLAGS_RELWITHASSERTS "-O2 -g1" CACHE STRING "Flags of the RelWithAsserts build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
add_compile_options(-Wall -Wextra -Werror)

# The DoA and the simulator are written to vectorise; x86-64-v3 (AVX2, FMA:
# every x86 server and NUC since 2013) doubles their speed over the x86-64
# baseline. The binaries check the CPU at start-up (common/cpu_check.h).
# -DSONOMAP_ARCH=native for this machine only, or "" for the baseline.
set(SONOMAP_ARCH "x86-64-v3" CACHE STRING "-march for x86-64 builds")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND SONOMAP_ARCH)
  add_compile_options(-march=${SONOMAP_ARCH})
endif()

option(SONOMAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(SONOMAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Fuzzing: a build with clang (CC=clang CXX=clang++), every library
# instrumented for libFuzzer's coverage and checked by ASan and UBSan; the
# targets are tests/fuzz/ (make test-fuzz, make fuzz).
option(SONOMAP_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
if(SONOMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SONOMAP_FUZZ needs clang: configure with CC=clang CXX=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -Wno-error)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Boost 1.81 REQUIRED COMPONENTS json)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Protobuf 3.21 REQUIRED)
find_package(SQLite3 3.40 REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
find_package(OpenCVComponents 4.6 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3 fftw3f)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(ALSA REQUIRED IMPORTED_TARGET alsa)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
find_package(BZip2 REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)

# Includes are written from the repository root ("common/pose2.h"); generated
# headers from the build root ("proto/sonomap/v1/agent.pb.h"). The root is NOT
# an include folder: each library exposes only its own folder, through an
# include root of its own that holds one link to it (sonomap_expose), so a
# target sees exactly the folders it links and a forbidden include fails to
# build (tested in tests/layout/).
function(sonomap_expose target folder)
  set(root ${PROJECT_BINARY_DIR}/include/${target})
  get_filename_component(parent ${root}/${folder} DIRECTORY)
  file(MAKE_DIRECTORY ${parent})
  if(NOT EXISTS ${root}/${folder})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${folder} ${root}/${folder} SYMBOLIC)
  endif()
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    target_include_directories(${target} INTERFACE ${root})
  else()
    target_include_directories(${target} PUBLIC ${root})
  endif()
endfunction()
configure_file(common/version.h.in ${PROJECT_BINARY_DIR}/generated/common/version.h @ONLY)

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(sensor)
add_subdirectory(wire)
add_subdirectory(mapping)
add_subdirectory(robot_agent)
add_subdirectory(server)
option(SONOMAP_WEB "Build the browser viewer (web/; needs npm) and run its tests" ON)
if(SONOMAP_WEB)
  add_subdirectory(web)
endif()

enable_testing()
add_subdirectory(tests)
