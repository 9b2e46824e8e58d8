<!-- Sonomap on a ROS 1 robot (ros/sonomap_ros/README.md).
     roslaunch sonomap_ros sonomap.launch array:=/path/uma16-4x4.json map:=/path/site.yaml start_pose:="[1.0, 2.0, 90]"
         server:=ws://mapper:8080 site:=plant-2 robot:=robot-7 token_file:=/etc/sonomap/robot-7.token -->
<launch>
  <arg name="agent" default="sonomap-agent" doc="the sonomap-agent binary"/>
  <arg name="array" doc="the array file (sonomap-array/1)"/>
  <arg name="map" doc="the site's map, ROS map_server YAML"/>
  <arg name="start_pose" doc="[x, y, yaw_deg] where the robot starts on the map"/>
  <arg name="scan_topics" default="[scan]"/>
  <arg name="odom_topic" default="odom" doc="empty: /tf odom -> base_link"/>
  <arg name="audio_topic" default="audio"/>
  <arg name="audio_info_topic" default="audio_info"/>
  <arg name="audio_format" default="" doc="S16LE, S32LE or F32LE when there is no AudioInfo"/>
  <arg name="audio_device" default="" doc="alsa:DEVICE: the array on this machine, captured by the agent (no audio topic)"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="map_frame" default="map"/>
  <arg name="frames_file" default="" doc="also write the frames here"/>
  <arg name="server" default="" doc="ws://HOST:PORT or wss://HOST:PORT of sonomap-server"/>
  <arg name="site" default=""/>
  <arg name="robot" default=""/>
  <arg name="token_file" default=""/>
  <arg name="rest_token_file" default="" doc="a viewer token, to read the site's sources"/>
  <arg name="spool" default=""/>
  <arg name="methods" default=""/>
  <arg name="sources_period" default="5.0"/>
  <node pkg="sonomap_ros" type="sonomap_ros_node" name="sonomap" output="screen" required="true">
    <param name="agent" value="$(arg agent)"/>
    <param name="array" value="$(arg array)"/>
    <param name="map" value="$(arg map)"/>
    <rosparam param="start_pose" subst_value="true">$(arg start_pose)</rosparam>
    <rosparam param="scan_topics" subst_value="true">$(arg scan_topics)</rosparam>
    <param name="odom_topic" value="$(arg odom_topic)"/>
    <param name="audio_topic" value="$(arg audio_topic)"/>
    <param name="audio_info_topic" value="$(arg audio_info_topic)"/>
    <param name="audio_format" value="$(arg audio_format)"/>
    <param name="audio_device" value="$(arg audio_device)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="frames_file" value="$(arg frames_file)"/>
    <param name="server" value="$(arg server)"/>
    <param name="site" value="$(arg site)"/>
    <param name="robot" value="$(arg robot)"/>
    <param name="token_file" value="$(arg token_file)"/>
    <param name="rest_token_file" value="$(arg rest_token_file)"/>
    <param name="spool" value="$(arg spool)"/>
    <param name="methods" value="$(arg methods)"/>
    <param name="sources_period" value="$(arg sources_period)"/>
  </node>
</launch>
