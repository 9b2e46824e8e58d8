#include "common/fftw_planner.h"

namespace sonomap {

std::mutex& FftwPlannerMutex() {
  static std::mutex mutex;
  return mutex;
}

}  // namespace sonomap
