# Finds the three OpenCV 4 libraries Sonomap uses (core, imgproc, imgcodecs)
# from Debian's per-component -dev packages. Debian ships OpenCVConfig.cmake
# only in the libopencv-dev metapackage, which pulls in every module (VTK,
# Qt, ...); this keeps the install to what is used.
# Defines the imported targets OpenCV::core, OpenCV::imgproc, OpenCV::imgcodecs.
find_path(OpenCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
file(STRINGS ${OpenCV_INCLUDE_DIR}/opencv2/core/version.hpp _cv_version_lines
     REGEX "#define CV_VERSION_(MAJOR|MINOR|REVISION) ")
foreach(part MAJOR MINOR REVISION)
  string(REGEX REPLACE ".*CV_VERSION_${part} +([0-9]+).*" "\\1" _cv_${part} "${_cv_version_lines}")
endforeach()
set(OpenCV_VERSION "${_cv_MAJOR}.${_cv_MINOR}.${_cv_REVISION}")
if(OpenCV_VERSION VERSION_LESS OpenCVComponents_FIND_VERSION)
  message(FATAL_ERROR "OpenCV ${OpenCV_VERSION} found, ${OpenCVComponents_FIND_VERSION} needed")
endif()
foreach(component core imgproc imgcodecs)
  find_library(OpenCV_${component}_LIBRARY opencv_${component} REQUIRED)
  add_library(OpenCV::${component} UNKNOWN IMPORTED)
  set_target_properties(OpenCV::${component} PROPERTIES
    IMPORTED_LOCATION ${OpenCV_${component}_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES ${OpenCV_INCLUDE_DIR})
endforeach()
message(STATUS "Found OpenCV ${OpenCV_VERSION} (core, imgproc, imgcodecs): ${OpenCV_INCLUDE_DIR}")
