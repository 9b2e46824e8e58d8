#include "robot_agent/commands.h"

#include "robot_agent/commands/agent_run.h"
#include "robot_agent/commands/command_common.h"
#include "robot_agent/commands/doa.h"
#include "robot_agent/commands/frames.h"
#include "robot_agent/commands/import.h"
#include "robot_agent/commands/inspect.h"
#include "robot_agent/commands/map.h"
#include "robot_agent/commands/record.h"
#include "robot_agent/commands/send.h"
#include "robot_agent/commands/sources.h"
#include "robot_agent/commands/world.h"

namespace sonomap::agent {

// The commands, their help and their options: one table (each command's
// code is in robot_agent/commands/, one file each).
const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"demo", "the agent alone: the corridor scenario through the frame pipeline into a frames file", "[options]",
       With({{"scenario", "FILE", "scenario to run", "robot_agent/scenarios/corridor-3src.json"},
             {"out", "DIR", "folder for the frames file", "demo"}},
            kSimOptions),
       RunDemo},
      {"simulate", "run the agent on a simulated scenario: DoA + localisation -> frames", "--scenario FILE [options]",
       With(With({{"scenario", "FILE", "scenario file (sonomap-scenario/1)", ""}}, kSimOptions), kFrameOptions),
       RunSimulate},
      {"replay", "run the agent on a recording directory: DoA + localisation -> frames", "--recording DIR [options]",
       With({{"recording", "DIR", "recording directory", ""}}, kFrameOptions),
       RunReplay},
      {"live", "run the agent on a live microphone array (ALSA) at a fixed pose: DoA -> frames",
       "--audio alsa:DEVICE --array FILE --map FILE.yaml [options]",
       With({{"audio", "alsa:DEVICE", "capture from this ALSA PCM (alsa:hw:1, alsa:hw:CARD=UMA16, alsa:default)", ""},
             {"array", "FILE", "the array's microphones, rate and full scale (sonomap-array/1, robot_agent/arrays/)", ""},
             {"pose", "X,Y,YAW_DEG", "where the array stands in the map (metres, degrees)", "0,0,0"},
             {"duration", "S", "seconds of capture", "0: until Ctrl-C or SIGTERM"}},
            kFrameOptions),
       RunLive},
      {"ros", "run the agent on a ROS robot: the ROS node's stream of lasers, odometry and audio (ros/sonomap_ros) -> frames",
       "--array FILE --map FILE.yaml --start-pose X,Y,YAW_DEG --scan TOPIC,... [options]",
       With({{"input", "FILE", "the node's stream (sonomap-ros-stream/1)", "-: stdin"},
             {"array", "FILE", "the array that makes the audio (sonomap-array/1, robot_agent/arrays/)", ""},
             {"start-pose", "X,Y,YAW_DEG", "where the robot starts on the map (metres, degrees)", ""},
             {"scan", "TOPIC,...", "sensor_msgs/LaserScan topics", ""},
             {"odom", "TOPIC", "nav_msgs/Odometry topic", "none: /tf odom -> base_link"},
             {"audio", "TOPIC|alsa:DEVICE", "audio_common_msgs/AudioData or AudioDataStamped topic; or alsa:DEVICE, the array on this machine (the stream then gives the lasers and odometry)", "/audio"},
             {"audio-info", "TOPIC", "audio_common_msgs/AudioInfo topic", "/audio_info"},
             {"audio-format", "F", "S16LE, S32LE or F32LE, for audio without AudioInfo", "AudioInfo's"},
             {"base-frame", "FRAME", "the robot's TF frame", "base_link"},
             {"odom-frame", "FRAME", "the odometry's TF frame, for odometry from /tf", "odom"},
             {"name", "LABEL", "the session's label", "ros"},
             {"csv-out", "FILE", "each frame's frames --csv lines as it is made, t since the Unix epoch (the node reads them)", ""}},
            kFrameOptions),
       RunRos},
      {"frames", "summarise a frames file, or print one CSV line per frame and audio scan", "FILE | --file FILE [--csv]",
       {{"file", "FILE", "frames file (sonomap-frames/3, /2 or /1)", ""},
        {"csv", "", "seq,t,x,y,theta_deg,method,peaks_deg per frame and scan", ""},
        {"allow-truncated", "", "exit 0 on a file cut short or damaged: read the frames before the damage", ""}},
       RunFrames, 1},
      {"record", "simulate a scenario and write a recording directory", "--scenario FILE --out DIR [options]",
       With({{"scenario", "FILE", "scenario file (sonomap-scenario/1)", ""},
             {"out", "DIR", "recording directory to write", ""}},
            kSimOptions),
       RunRecord},
      {"map", "export a scenario's prior occupancy grid (ROS map_server PGM+YAML)", "--scenario FILE --out FILE.yaml",
       {{"scenario", "FILE", "scenario file", ""}, {"out", "FILE.yaml", "map YAML to write (the PGM and a PNG for people go beside it)", ""}},
       RunMap},
      {"doa", "compute the direction-of-arrival scans of a recording", "--recording DIR [options]",
       {{"recording", "DIR", "recording directory", ""},
        {"method", "M", "srp, srp_phat or music", "the first of the recording's processing.methods"},
        {"azimuths", "N", "steering directions", "the recording's processing.azimuths"},
        {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the recording's"},
        {"out", "FILE.csv", "one row per scan: t_s, peaks_deg, peaks_db, then dB at each azimuth (db_az_DEG, robot frame)",
         "none: summary only"},
        {"plot", "FILE.png", "azimuth-time plot (fixed size, one dB scale, true bearings when known)", ""},
        {"quiet", "", "no progress output", ""}},
       RunDoa},
      {"world", "draw a scenario at random from a stated distribution of sites (rooms, L-shapes, corridors, joined rooms)",
       "--seed N --out FILE.json [--class NAME]", kWorldOptions, RunWorld},
      {"sources", "map frames files offline with the server's engines: every engine's sources and map picture",
       "FILE... --out DIR [options]", kSourcesOptions, RunSources, 1000},
      {"send", "stream a frames file (an agent's --out, or a server's archive of a session) to a server as a new session",
       "FILE --server ws://HOST:PORT [options]", SendOptions(), RunSend, 1},
      {"import", "convert a ROS 1 bag (lasers, odometry, audio_common audio) to a recording directory",
       "--bag FILE --out DIR --array FILE --start-pose X,Y,YAW_DEG [options]",
       {{"bag", "FILE", "ROS 1 bag (format 2.0; plain, bz2 or lz4 chunks)", ""},
        {"out", "DIR", "recording directory to write", ""},
        {"array", "FILE", "the array that made the bag's audio (sonomap-array/1, robot_agent/arrays/)", ""},
        {"start-pose", "X,Y,YAW_DEG", "where the run started on the map (metres, degrees)", ""},
        {"map", "FILE.yaml", "the site's prior map (ROS map_server YAML)", "the bag's nav_msgs/OccupancyGrid"},
        {"scan", "TOPIC,...", "sensor_msgs/LaserScan topics", "every LaserScan topic"},
        {"odom", "TOPIC", "nav_msgs/Odometry topic", "the only one, else /tf odom -> base_link"},
        {"audio", "TOPIC", "audio_common_msgs/AudioData or AudioDataStamped topic", "the only one"},
        {"audio-info", "TOPIC", "audio_common_msgs/AudioInfo topic", "the only one"},
        {"audio-format", "F", "S16LE, S32LE or F32LE, for a bag without AudioInfo", "AudioInfo's"},
        {"base-frame", "FRAME", "the robot's TF frame (lasers are mounted on it)", "base_link"},
        {"odom-frame", "FRAME", "the odometry's TF frame, for odometry from /tf", "odom"},
        {"name", "LABEL", "the recording's label", "the bag's file name"},
        {"force", "", "replace an existing recording at --out", ""},
        {"quiet", "", "no progress output", ""}},
       RunImport},
      {"inspect", "check a recording directory in full (every file, every sample) and summarise it", "--recording DIR",
       {{"recording", "DIR", "recording directory", ""}, {"quiet", "", "no progress output", ""}},
       RunInspect},
  };
  return commands;
}

}  // namespace sonomap::agent
