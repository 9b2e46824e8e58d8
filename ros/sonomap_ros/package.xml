<?xml version="1.0"?>
<package format="2">
  <name>sonomap_ros</name>
  <version>0.1.0</version>
  <description>Sonomap's agent on a ROS 1 robot: lasers, odometry and audio_common audio to Sonomap's sound maps; the pose, the DoA peaks and the site's sources back as markers for RViz.</description>
  <maintainer email="team@sonomap.invalid">Sonomap</maintainer>
  <license>Proprietary</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
</package>
