#pragma once
// The server's (and any program's) event log on stderr: one line per event.
// Text, as people read it ("sonomap-server: closing session 7: ..."), or
// JSON with --log-format json, as log collectors read it:
//   {"ts":"2026-12-15T06:30:00.123Z","level":"warn","program":"sonomap-server",
//    "event":"session_closed","msg":"closing session 7: ..."}
// Events below the configured level are dropped. Safe from any thread: a
// line is written whole.

#include <map>
#include <string>
#include <string_view>

#include "common/status.h"

namespace sonomap {

enum class LogLevel { kError = 0, kWarn = 1, kInfo = 2, kDebug = 3 };

struct LogOptions {
  std::string program = "sonomap";
  bool json = false;
  LogLevel level = LogLevel::kInfo;
};

// Before any thread logs (start-up).
void ConfigureLog(const LogOptions& options);
// "error", "warn", "info", "debug"; the error names the value.
Result<LogLevel> ParseLogLevel(std::string_view name);

// `event` is a short snake_case name for machines; `message` the text for people.
void Log(LogLevel level, std::string_view event, const std::string& message);
inline void LogError(std::string_view event, const std::string& message) { Log(LogLevel::kError, event, message); }
inline void LogWarn(std::string_view event, const std::string& message) { Log(LogLevel::kWarn, event, message); }
inline void LogInfo(std::string_view event, const std::string& message) { Log(LogLevel::kInfo, event, message); }

// At most kLinesPerSecond lines of one event a second: a flood of one kind
// (2,000 refused Hellos in 2 s) cannot drown the log or fill its disk. The
// lines past it are counted, and said in one line ("N more ... not written")
// with the event's first line of a later second. Log applies it; pure, for
// tests.
class LogRateLimit {
 public:
  static constexpr int kLinesPerSecond = 20;
  // True when a line of `event` at `unix_ms` is to be written; `suppressed`
  // gets how many of it were dropped since its last written line, when that
  // is to be said first (0 otherwise).
  bool Admit(std::string_view event, int64_t unix_ms, int64_t& suppressed);

 private:
  struct Window {
    int64_t start_ms = 0;
    int lines = 0;
    int64_t dropped = 0;
  };
  std::map<std::string, Window, std::less<>> windows_;  // events are a program's fixed names
};

// The line Log would write (for tests), without the newline.
std::string FormatLogLine(const LogOptions& options, LogLevel level, std::string_view event, const std::string& message,
                          int64_t unix_ms);

}  // namespace sonomap
