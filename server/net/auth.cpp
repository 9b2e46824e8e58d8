#include "server/net/auth.h"

#include <fstream>
#include <sstream>

namespace sonomap::net {
namespace {

// Compares without an early exit, so the time taken does not reveal how much
// of a token matched.
bool ConstantTimeEqual(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  const size_t n = std::max(a.size(), b.size());
  for (size_t i = 0; i < n; ++i)
    diff |= static_cast<unsigned char>((i < a.size() ? a[i] : 0) ^ (i < b.size() ? b[i] : 0));
  return diff == 0;
}

}  // namespace

Result<Auth> Auth::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::Error(path + ": cannot open");
  Auth auth;
  auth.enabled_ = true;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    // A comment runs from a '#' at the start of a word to the end of the line.
    for (size_t i = 0; i < line.size(); ++i)
      if (line[i] == '#' && (i == 0 || line[i - 1] == ' ' || line[i - 1] == '\t')) {
        line.resize(i);
        break;
      }
    std::istringstream words(line);
    std::string token, role, robot, extra;
    words >> token >> role >> robot >> extra;
    if (token.empty()) continue;
    const std::string where = path + ": line " + std::to_string(n);
    if (!extra.empty()) return Status::Error(where + ": expected TOKEN ROLE [ROBOT_ID], got more: \"" + extra + "\"");
    for (const auto& e : auth.entries_)
      if (e.token == token) return Status::Error(where + ": this token is already given on an earlier line");
    if (token.size() < 16) return Status::Error(where + ": a token needs at least 16 characters");
    Principal p;
    if (role == "agent") {
      if (robot.empty()) return Status::Error(where + ": an agent token needs its robot id");
      p = {Role::kAgent, robot};
    } else if (role == "viewer") {
      p = {Role::kViewer, ""};
    } else if (role == "admin") {
      p = {Role::kAdmin, ""};
    } else {
      return Status::Error(where + ": role: expected agent, viewer or admin, got \"" + role + "\"");
    }
    auth.entries_.push_back({token, p});
  }
  if (auth.entries_.empty()) return Status::Error(path + ": no tokens");
  return auth;
}

std::optional<Principal> Auth::Check(const std::string& token) const {
  if (!enabled_) return Principal{Role::kAdmin, ""};
  size_t match = entries_.size();
  for (size_t i = 0; i < entries_.size(); ++i)  // every entry, always: no timing hint either
    if (ConstantTimeEqual(entries_[i].token, token) && match == entries_.size()) match = i;
  if (match == entries_.size()) return std::nullopt;
  return entries_[match].principal;
}

}  // namespace sonomap::net
