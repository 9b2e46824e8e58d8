#pragma once
// Tokens and roles (--auth FILE). One token a line: `TOKEN ROLE [ROBOT_ID]
// [sites=NAME,NAME...]`, ROLE agent (then ROBOT_ID is required: the robot
// the token speaks for; `sites=` limits the sites it may create and write,
// else any), viewer or admin; blank lines and lines starting with # are
// ignored. Tokens are compared in constant time.

#include <algorithm>
#include <chrono>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::net {

enum class Role { kAgent, kViewer, kAdmin };

struct Principal {
  Role role;
  std::string robot_id;            // agents only
  std::vector<std::string> sites = {};  // agents only: the sites it may write; empty = any
  bool MayWriteSite(const std::string& site) const {
    return sites.empty() || std::find(sites.begin(), sites.end(), site) != sites.end();
  }
};

class Auth {
 public:
  // No file: everyone is admin (only allowed on loopback; see server.h).
  static Auth Open() { return Auth(); }
  static Result<Auth> Load(const std::string& path);

  bool enabled() const { return enabled_; }
  // The principal for a presented token, if any matches.
  std::optional<Principal> Check(const std::string& token) const;

  // A token's id: the first 16 bytes of its SHA-256, in hex. What a shared
  // sign-in cookie names (LoginSessions::ShareAcrossShards): not the token.
  static std::string TokenId(const std::string& token);
  // The principal of the token with this id, if the file still has it.
  std::optional<Principal> CheckId(const std::string& token_id) const;
  // A key derived from the whole file (SHA-256 of a label and its bytes):
  // the same on every server that loads the same file, unknown to anyone who
  // has not read it, and new whenever a token changes. "" without a file.
  const std::string& file_key() const { return file_key_; }

 private:
  struct Entry {
    std::string token, id;
    Principal principal;
  };
  bool enabled_ = false;
  std::vector<Entry> entries_;
  std::string file_key_;
};

// Browser sign-ins (POST /api/v1/login): a token exchanged for a random
// session id, sent back as an HttpOnly, SameSite=Strict cookie, valid
// `ttl_s` seconds or until logout. Held in memory only: a restart signs
// everyone out. At most `max_sessions` at once (expired ones are dropped
// first), so a flood of sign-ins cannot grow the server without bound.
//
// Behind a proxy in front of several servers (deploy/shards/), one sign-in
// must hold on each: ShareAcrossShards makes the cookie a signed statement
// instead, "v1.EXPIRES.TOKEN_ID.MAC" (expiry in Unix seconds, the token's id,
// HMAC-SHA256 under the token file's key), that every server given the same
// token file checks alone. It holds until it expires or its token leaves
// the file; a logout ends it on the server that gets the logout (and the
// browser drops it), not on the others: a copy taken before the logout
// works there until it expires.
class LoginSessions {
 public:
  static constexpr const char* kCookie = "sonomap_session";
  explicit LoginSessions(int ttl_s, size_t max_sessions = 10000) : ttl_(ttl_s), max_sessions_(max_sessions) {}
  // Signed cookies under `key`, their principals by token id from `auth`
  // (which must outlive this).
  void ShareAcrossShards(std::string key, const Auth* auth);
  // A new session id (64 hex digits from the kernel's CSPRNG; signed: the
  // statement above for `token`), or "" when full. A tenth of the slots is
  // kept for admins: viewers signing in over and over cannot lock an admin out.
  std::string Create(const Principal& who, const std::string& token = "");
  std::optional<Principal> Check(const std::string& id) const;
  void Remove(const std::string& id);
  int ttl_s() const { return static_cast<int>(ttl_.count()); }

 private:
  using Clock = std::chrono::steady_clock;
  struct Entry {
    Principal who;
    Clock::time_point expires;
  };
  std::string Mac(const std::string& statement) const;
  std::optional<Principal> CheckSigned(const std::string& id) const;
  const std::chrono::seconds ttl_;
  const size_t max_sessions_;
  mutable std::mutex mutex_;
  std::map<std::string, Entry> sessions_;
  std::string key_;  // signed cookies: the MAC's key ("": ids in sessions_)
  const Auth* auth_ = nullptr;
  std::map<std::string, int64_t> signed_out_;  // signed cookies logged out here, to their expiry (Unix s)
};

// Wrong sign-ins per client address: after kFreeFailures within kWindow,
// that address is refused (429) until its window ends; a right one clears
// it. Tokens are too long to guess, but a flood of guesses is then slow and
// visible (sonomap_auth_failures_total).
class SignInThrottle {
 public:
  static constexpr int kFreeFailures = 10;
  static constexpr std::chrono::seconds kWindow{60};
  // 0 when `address` may try now, else the seconds until it may.
  int WaitSeconds(const std::string& address);
  void Failed(const std::string& address);
  void Succeeded(const std::string& address);

 private:
  using Clock = std::chrono::steady_clock;
  struct Entry {
    int failures = 0;
    Clock::time_point window_start;
  };
  std::mutex mutex_;
  std::map<std::string, Entry> by_address_;  // at most kMaxAddresses (expired windows go first)
  static constexpr size_t kMaxAddresses = 100000;
};

// The value of cookie `name` in a Cookie header ("" when absent).
std::string CookieValue(std::string_view cookie_header, std::string_view name);

}  // namespace sonomap::net
