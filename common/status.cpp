#include "common/status.h"

#include <iomanip>
#include <sstream>

namespace sonomap {

std::string NumberText(double value) {
  std::ostringstream s;
  s << std::setprecision(12) << value;
  return s.str();
}

}  // namespace sonomap
