#pragma once
// Worlds drawn at random from a stated distribution of sites, for measuring
// the engines on worlds nobody tuned them for (the shipped scenarios are
// regression examples). A world is a scenario (FORMAT.md) that passes the
// scenario validator: a drivable, collision-free path.
//
// The distribution (each draw independent, uniform unless said):
//  - floor plan by class: `room` (rectangle, sides 4-14 m), `l_shape` (a
//    rectangle of 6-20 m with one corner quadrant cut away), `corridor`
//    (a ring corridor 1.6-3 m wide around a closed block, outside 8-20 m),
//    `rooms` (two rooms of 4-10 m side by side, joined by a 1.2 m door);
//  - absorption from a drawn RT60 in [0.2, 1.5] s by Eyring's formula over
//    walls, floor and a ceiling of 2.5-4 m;
//  - 1-6 sources at least 1.2 m apart: against a wall (0-0.5 m off it,
//    facing into the room within ±45°), in a corner, free-standing, or on a
//    desk above the lasers' plane (no body the lasers see); omni, cardioid
//    or supercardioid; 55-85 dB SPL at 1 m; one of the simulator's signals
//    (their energy spans 300-8000 Hz); a third of them on or off for half
//    the session;
//  - boxes the lasers see (furniture, machine bodies) in free floor;
//  - an array: circular (4-16 microphones, 0.04-0.3 m), a 4 × 4 planar grid
//    (pitch 0.02-0.06 m, as common USB arrays), or linear (4-8
//    microphones, pitch 0.03-0.06 m); at 16, 44.1 or 48 kHz; its
//    processing band is 1 kHz up to the lower of 5 kHz and 90 % of the
//    array's spatial aliasing frequency c / (2 × closest pitch);
//  - a path: a loop at 0.9-1.4 m from the walls (once or twice), the loop
//    out and back, or only part of it.
// Pure: no I/O (the caller writes the JSON).

#include <array>
#include <limits>
#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::sim {

// The floor-plan classes, in the order `--class` lists them.
const std::vector<std::string>& WorldClasses();

// A scenario's JSON text drawn from the distribution above with `seed`
// (`world_class` "" draws the class too). The same seed and class give the
// same text. An error names an unknown class, or says that no valid world
// was found in the attempts allowed (a defect of the generator, not of the
// seed).
Result<std::string> GenerateWorld(uint64_t seed, const std::string& world_class = "");

// The audible label of generated worlds (FORMAT.md, "Generated worlds"): a
// source is audible when, along at least 1 m of the path driven while it
// sounds, the robot has a line of sight to it (no wall segment between) and
// its direct sound at the array, raised by the array's gain against a
// diffuse field (10 log10 M for M microphones: delay-and-sum's bound),
// stands 3 dB (a scan peak's least prominence) above the diffuse field
// there: the reverberant level of every source sounding then (L_w +
// 10 log10(4 / A), L_w = L(1 m) + 11 dB - the pattern's directivity index,
// A = S (-ln(1 - a)) / (1 - a), the room constant's Eyring form the
// simulator's late tail has; Sabine's S a for small a) with the background
// and the robot's own noise. Levels are broadband: the band's share is
// alike for direct and diffuse sound.
struct HeardSource {
  std::array<double, 2> at;       // world, metres
  double height;                  // metres above the floor
  double level_1m;                // dB SPL on axis at 1 m
  double orientation;             // main axis, world radians
  double directivity_index_db;    // Directivity::IndexDb
  std::string directivity;        // omni, cardioid, supercardioid
  // When it sounds: [on, off) seconds of the session (off: infinity).
  std::vector<std::array<double, 2>> active = {{0, std::numeric_limits<double>::infinity()}};
};
// Where the robot is when: the path as driven (sim::PathFollower's true
// motion), sampled in time.
struct TimedPoint {
  std::array<double, 2> at;  // world, metres
  double t_s;                // seconds since the session's start
};
std::vector<TimedPoint> DrivenPath(const Robot& robot, double step_s = 0.05);
std::vector<bool> AudibleSources(const std::vector<HeardSource>& sources,
                                 const std::vector<std::array<std::array<double, 2>, 2>>& walls,
                                 const std::vector<TimedPoint>& path, double array_height, size_t microphones,
                                 double absorption_area_m2, double background_db, double self_noise_db);

}  // namespace sonomap::sim
