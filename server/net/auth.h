#pragma once
// Tokens and roles (--auth FILE). One token a line: `TOKEN ROLE [ROBOT_ID]`,
// ROLE agent (then ROBOT_ID is required: the robot the token speaks for),
// viewer or admin; blank lines and lines starting with # are ignored.
// Tokens are compared in constant time.

#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::net {

enum class Role { kAgent, kViewer, kAdmin };

struct Principal {
  Role role;
  std::string robot_id;  // agents only
};

class Auth {
 public:
  // No file: everyone is admin (only allowed on loopback; see server.h).
  static Auth Open() { return Auth(); }
  static Result<Auth> Load(const std::string& path);

  bool enabled() const { return enabled_; }
  // The principal for a presented token, if any matches.
  std::optional<Principal> Check(const std::string& token) const;

 private:
  struct Entry {
    std::string token;
    Principal principal;
  };
  bool enabled_ = false;
  std::vector<Entry> entries_;
};

}  // namespace sonomap::net
