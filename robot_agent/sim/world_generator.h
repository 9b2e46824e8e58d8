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
//  - absorption from a drawn RT60 in [0.2, 1.5] s by Sabine's formula over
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

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::sim {

// The floor-plan classes, in the order `--class` lists them.
const std::vector<std::string>& WorldClasses();

// A scenario's JSON text drawn from the distribution above with `seed`
// (`world_class` "" draws the class too). The same seed and class give the
// same text. An error names an unknown class, or says that no valid world
// was found in the attempts allowed (a defect of the generator, not of the
// seed).
Result<std::string> GenerateWorld(uint64_t seed, const std::string& world_class = "");

}  // namespace sonomap::sim
