#include "common/log.h"

#include <boost/json.hpp>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

#include "common/json_text.h"

namespace sonomap {
namespace {

std::mutex& Mutex() {
  static std::mutex m;
  return m;
}
LogOptions& Options() {
  static LogOptions o;
  return o;
}
const char* LevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kError: return "error";
    case LogLevel::kWarn: return "warn";
    case LogLevel::kInfo: return "info";
    case LogLevel::kDebug: return "debug";
  }
  return "info";
}

}  // namespace

void ConfigureLog(const LogOptions& options) {
  std::lock_guard<std::mutex> lock(Mutex());
  Options() = options;
}

Result<LogLevel> ParseLogLevel(std::string_view name) {
  for (LogLevel l : {LogLevel::kError, LogLevel::kWarn, LogLevel::kInfo, LogLevel::kDebug})
    if (name == LevelName(l)) return l;
  return Status::Error("--log-level: expected error, warn, info or debug, got \"" + std::string(name) + "\"");
}

std::string FormatLogLine(const LogOptions& options, LogLevel level, std::string_view event, const std::string& message,
                          int64_t unix_ms) {
  if (!options.json) return options.program + ": " + message;
  const std::time_t seconds = static_cast<std::time_t>(unix_ms / 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char ts[96];
  std::snprintf(ts, sizeof ts, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1, utc.tm_mday,
                utc.tm_hour, utc.tm_min, utc.tm_sec, static_cast<int>(unix_ms % 1000));
  // Through the JSON writer: a message quoting client input cannot break the line or add keys.
  return JsonText(boost::json::object{{"ts", ts},
                                                    {"level", LevelName(level)},
                                                    {"program", options.program},
                                                    {"event", event},
                                                    {"msg", message}});
}

bool LogRateLimit::Admit(std::string_view event, int64_t unix_ms, int64_t& suppressed) {
  suppressed = 0;
  auto it = windows_.find(event);
  if (it == windows_.end()) it = windows_.emplace(std::string(event), Window{unix_ms, 0, 0}).first;
  Window& w = it->second;
  if (unix_ms - w.start_ms >= 1000) {
    suppressed = w.dropped;
    w = {unix_ms, 0, 0};
  }
  if (++w.lines > kLinesPerSecond) {
    ++w.dropped;
    return false;
  }
  return true;
}

void Log(LogLevel level, std::string_view event, const std::string& message) {
  const int64_t now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                             std::chrono::system_clock::now().time_since_epoch()).count();
  std::lock_guard<std::mutex> lock(Mutex());
  const LogOptions& options = Options();
  if (static_cast<int>(level) > static_cast<int>(options.level)) return;
  static LogRateLimit limit;  // under Mutex()
  int64_t suppressed = 0;
  const bool admitted = limit.Admit(event, now_ms, suppressed);
  std::string line;
  if (suppressed > 0)
    line = FormatLogLine(options, LogLevel::kWarn, "log_suppressed",
                         std::to_string(suppressed) + " more \"" + std::string(event) + "\" lines were not written (at most " +
                             std::to_string(LogRateLimit::kLinesPerSecond) + " a second)",
                         now_ms) + '\n';
  if (!admitted) {
    if (!line.empty()) std::fwrite(line.data(), 1, line.size(), stderr);
    return;
  }
  line += FormatLogLine(options, level, event, message, now_ms);
  line += '\n';
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace sonomap
