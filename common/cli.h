#pragma once
// Command-line options for the Sonomap binaries: `--name value`,
// `--name=value` and boolean `--flag`. Every option is declared with its help
// text, so `--help` and the errors come from one table; an unknown option or a
// missing value is an error that names it.

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap {

struct CliOption {
  std::string name;          // without the leading "--"
  std::string value_name;    // empty for a boolean flag
  std::string help;
  std::string default_value; // shown in --help; empty = none
};

class CliArgs {
 public:
  // Parses argv[first..argc) against `options`. Positional arguments are
  // kept. An option given twice is an error (one of the two would be
  // ignored). Settings layered from a file and the environment: common/settings.h.
  static Result<CliArgs> Parse(int argc, char** argv, int first, const std::vector<CliOption>& options);

  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> Get(const std::string& name) const;
  std::string GetOr(const std::string& name, const std::string& fallback) const;
  // Parses a number option; the error names the option and the value.
  Result<double> GetDouble(const std::string& name, double fallback) const;
  Result<long long> GetInt(const std::string& name, long long fallback) const;
  // And within [min, max] (the error states the range and the value given).
  Result<long long> GetInt(const std::string& name, long long fallback, long long min, long long max) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

// A whole string as a number: finite, nothing before or after it. The
// error says what was expected and what came ("expected an integer in
// [1, 256], got \"0\""); callers prefix where it came from.
Result<double> ParseNumber(const std::string& text);
Result<long long> ParseInteger(const std::string& text);
Result<long long> ParseInteger(const std::string& text, long long min, long long max);

// "  --name VALUE   help (default: x)" lines, aligned.
std::string FormatOptions(const std::vector<CliOption>& options);

}  // namespace sonomap
