#pragma once
// FFTW's planner is not thread-safe (executing a plan is): every plan in
// the process is made and destroyed under this one mutex.

#include <mutex>

namespace sonomap {

std::mutex& FftwPlannerMutex();

}  // namespace sonomap
