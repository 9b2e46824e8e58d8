#pragma once
// The one rule for the names of sites and robots, at ingest and in REST
// paths alike: 1 to 64 characters of [A-Za-z0-9._-], not starting with a
// dot and without "..", so that every name that can be stored can be
// addressed in a URL and none looks like a path step.

#include <string_view>

namespace sonomap {

inline bool IsValidName(std::string_view s) {
  if (s.empty() || s.size() > 64 || s.front() == '.' || s.find("..") != std::string_view::npos) return false;
  for (char c : s)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.'))
      return false;
  return true;
}

inline constexpr const char* kNameRule = "1-64 characters of [A-Za-z0-9._-], not starting with '.' and without \"..\"";

}  // namespace sonomap
