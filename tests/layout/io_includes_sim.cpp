// Must NOT compile: recordings (robot_agent/io) never see the simulator.
#include "robot_agent/sim/simulator.h"
