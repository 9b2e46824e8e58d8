#include "server/net/auth.h"

#include <algorithm>
#include <filesystem>

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <sys/random.h>

#include <charconv>
#include <fstream>
#include <iterator>
#include <sstream>

#include "common/names.h"
#include "common/sha256.h"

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
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return Status::Error(path + ": is a folder; expected the auth file (TOKEN ROLE [ROBOT] lines)");
  std::ifstream file(path, std::ios::binary);
  if (!file) return Status::Error(path + ": cannot open");
  const std::string text((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  std::istringstream in(text);
  Auth auth;
  auth.enabled_ = true;
  auth.file_key_ = Sha256Hex("sonomap sign-in key v1\n" + text);
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    // A comment runs from a '#' at the start of a word to the end of the line.
    for (size_t i = 0; i < line.size(); ++i)
      if (line[i] == '#' && (i == 0 || line[i - 1] == ' ' || line[i - 1] == '\t')) {
        line.resize(i);
        break;
      }
    std::istringstream words(line);
    std::string token, role, robot, scope, extra;
    words >> token >> role >> robot >> scope >> extra;
    if (token.empty()) continue;
    const std::string where = path + ": line " + std::to_string(n);
    if (!extra.empty())
      return Status::Error(where + ": expected TOKEN ROLE [ROBOT_ID] [sites=NAME,...], got more: \"" + extra + "\"");
    for (const auto& e : auth.entries_)
      if (e.token == token) return Status::Error(where + ": this token is already given on an earlier line");
    if (token.size() < 16) return Status::Error(where + ": a token needs at least 16 characters");
    Principal p;
    if (role == "agent") {
      if (robot.empty() || robot.rfind("sites=", 0) == 0) return Status::Error(where + ": an agent token needs its robot id");
      p = {Role::kAgent, robot, {}};
      if (!scope.empty()) {
        if (scope.rfind("sites=", 0) != 0)
          return Status::Error(where + ": expected sites=NAME,... after the robot id, got \"" + scope + "\"");
        std::istringstream list(scope.substr(6));
        for (std::string site; std::getline(list, site, ',');) {
          if (!IsValidName(site))
            return Status::Error(where + ": sites: expected names of " + std::string(kNameRule) + ", got \"" + site + "\"");
          p.sites.push_back(site);
        }
        if (p.sites.empty()) return Status::Error(where + ": sites=: expected at least one site name");
      }
    } else if (role == "viewer" || role == "admin") {
      if (!robot.empty()) return Status::Error(where + ": a " + role + " token takes no robot id or sites, got \"" + robot + "\"");
      p = {role == "viewer" ? Role::kViewer : Role::kAdmin, "", {}};
    } else {
      return Status::Error(where + ": role: expected agent, viewer or admin, got \"" + role + "\"");
    }
    auth.entries_.push_back({token, TokenId(token), p});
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

std::string Auth::TokenId(const std::string& token) { return Sha256Hex(token).substr(0, 32); }

std::optional<Principal> Auth::CheckId(const std::string& token_id) const {
  if (!enabled_) return Principal{Role::kAdmin, ""};
  size_t match = entries_.size();
  for (size_t i = 0; i < entries_.size(); ++i)
    if (ConstantTimeEqual(entries_[i].id, token_id) && match == entries_.size()) match = i;
  if (match == entries_.size()) return std::nullopt;
  return entries_[match].principal;
}

void LoginSessions::ShareAcrossShards(std::string key, const Auth* auth) {
  key_ = std::move(key);
  auth_ = auth;
}

std::string LoginSessions::Mac(const std::string& statement) const {
  unsigned char mac[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  HMAC(EVP_sha256(), key_.data(), static_cast<int>(key_.size()), reinterpret_cast<const unsigned char*>(statement.data()),
       statement.size(), mac, &size);
  static const char kHex[] = "0123456789abcdef";
  std::string hex;
  for (unsigned int i = 0; i < size; ++i) {
    hex += kHex[mac[i] >> 4];
    hex += kHex[mac[i] & 15];
  }
  return hex;
}

namespace {
int64_t UnixSecondsNow() {
  return std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}
}  // namespace

std::optional<Principal> LoginSessions::CheckSigned(const std::string& id) const {
  // v1.EXPIRES.TOKEN_ID.MAC
  const size_t a = id.find('.'), b = id.find('.', a + 1), c = b == std::string::npos ? b : id.find('.', b + 1);
  if (id.compare(0, a, "v1") != 0 || c == std::string::npos) return std::nullopt;
  const std::string statement = id.substr(0, c), mac = id.substr(c + 1);
  const std::string expected = Mac(statement);
  if (mac.size() != expected.size() || CRYPTO_memcmp(mac.data(), expected.data(), mac.size()) != 0) return std::nullopt;
  int64_t expires = 0;
  const auto parsed = std::from_chars(id.data() + a + 1, id.data() + b, expires);
  if (parsed.ec != std::errc() || parsed.ptr != id.data() + b || expires <= UnixSecondsNow()) return std::nullopt;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (signed_out_.count(id)) return std::nullopt;
  }
  // The token must still be in the file, with the role it has there now.
  auto who = auth_->CheckId(id.substr(b + 1, c - b - 1));
  if (!who || who->role == Role::kAgent) return std::nullopt;
  return who;
}

std::string LoginSessions::Create(const Principal& who, const std::string& token) {
  if (!key_.empty()) {
    const std::string statement = "v1." + std::to_string(UnixSecondsNow() + ttl_.count()) + "." + Auth::TokenId(token);
    return statement + "." + Mac(statement);
  }
  unsigned char bytes[32];
  for (size_t got = 0; got < sizeof bytes;) {
    const ssize_t n = getrandom(bytes + got, sizeof bytes - got, 0);
    if (n <= 0) return "";
    got += static_cast<size_t>(n);
  }
  static const char kHex[] = "0123456789abcdef";
  std::string id;
  for (unsigned char b : bytes) {
    id += kHex[b >> 4];
    id += kHex[b & 15];
  }
  const auto now = Clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  const size_t for_others = max_sessions_ - max_sessions_ / 10;  // the rest is admins' alone
  const auto count_others = [&] {
    return static_cast<size_t>(std::count_if(sessions_.begin(), sessions_.end(),
                                             [](const auto& s) { return s.second.who.role != Role::kAdmin; }));
  };
  const bool admin = who.role == Role::kAdmin;
  const auto full = [&] { return sessions_.size() >= max_sessions_ || (!admin && sessions_.size() >= for_others && count_others() >= for_others); };
  if (full())
    for (auto it = sessions_.begin(); it != sessions_.end();) it = it->second.expires <= now ? sessions_.erase(it) : std::next(it);
  if (full()) return "";
  sessions_[id] = {who, now + ttl_};
  return id;
}

int SignInThrottle::WaitSeconds(const std::string& address) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = by_address_.find(address);
  if (it == by_address_.end() || it->second.failures < kFreeFailures) return 0;
  const auto left = it->second.window_start + kWindow - Clock::now();
  if (left <= Clock::duration::zero()) {
    by_address_.erase(it);
    return 0;
  }
  return static_cast<int>(std::chrono::ceil<std::chrono::seconds>(left).count());
}

void SignInThrottle::Failed(const std::string& address) {
  const auto now = Clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  if (by_address_.size() >= kMaxAddresses)
    for (auto it = by_address_.begin(); it != by_address_.end();)
      it = it->second.window_start + kWindow <= now ? by_address_.erase(it) : std::next(it);
  if (by_address_.size() >= kMaxAddresses && !by_address_.count(address)) return;  // past the cap: counted in the metric only
  Entry& e = by_address_[address];
  if (e.failures == 0 || e.window_start + kWindow <= now) e = {0, now};
  ++e.failures;
}

void SignInThrottle::Succeeded(const std::string& address) {
  std::lock_guard<std::mutex> lock(mutex_);
  by_address_.erase(address);
}

std::optional<Principal> LoginSessions::Check(const std::string& id) const {
  if (id.empty()) return std::nullopt;
  if (!key_.empty()) return CheckSigned(id);
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = sessions_.find(id);  // ids are random: a lookup reveals nothing worth timing
  if (it == sessions_.end() || it->second.expires <= Clock::now()) return std::nullopt;
  return it->second.who;
}

void LoginSessions::Remove(const std::string& id) {
  if (!key_.empty()) {
    if (!CheckSigned(id)) return;  // only a valid one is kept, to its expiry: a flood of made-up ones costs nothing
    const size_t a = id.find('.');
    int64_t expires = 0;
    std::from_chars(id.data() + a + 1, id.data() + id.find('.', a + 1), expires);
    const int64_t now = UnixSecondsNow();
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = signed_out_.begin(); it != signed_out_.end();) it = it->second <= now ? signed_out_.erase(it) : std::next(it);
    if (signed_out_.size() < max_sessions_) signed_out_[id] = expires;
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  sessions_.erase(id);
}

std::string CookieValue(std::string_view header, std::string_view name) {
  // "a=1; b=2": pairs split by ';', blanks around them ignored.
  while (!header.empty()) {
    const size_t semi = header.find(';');
    std::string_view pair = header.substr(0, semi);
    header = semi == std::string_view::npos ? std::string_view() : header.substr(semi + 1);
    while (!pair.empty() && (pair.front() == ' ' || pair.front() == '\t')) pair.remove_prefix(1);
    const size_t eq = pair.find('=');
    if (eq == std::string_view::npos || pair.substr(0, eq) != name) continue;
    std::string_view value = pair.substr(eq + 1);
    while (!value.empty() && (value.back() == ' ' || value.back() == '\t')) value.remove_suffix(1);
    return std::string(value);
  }
  return "";
}

}  // namespace sonomap::net
