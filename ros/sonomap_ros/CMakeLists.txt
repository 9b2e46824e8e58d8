# For a catkin workspace (catkin_make installs the node); Sonomap's own
# build does not use it: the node runs from this folder (README.md).
cmake_minimum_required(VERSION 3.0.2)
project(sonomap_ros)
find_package(catkin REQUIRED)
catkin_package()
catkin_install_python(PROGRAMS scripts/sonomap_ros_node DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch src DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
