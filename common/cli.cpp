#include "common/cli.h"

#include <algorithm>
#include <charconv>
#include <limits>
#include <cmath>

namespace sonomap {

Result<CliArgs> CliArgs::Parse(int argc, char** argv, int first, const std::vector<CliOption>& options) {
  CliArgs args;
  for (int i = first; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg.rfind("--", 0) != 0 || arg == "--") {
      args.positional_.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::optional<std::string> value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
    }
    const auto it = std::find_if(options.begin(), options.end(),
                                 [&](const CliOption& o) { return o.name == name; });
    if (it == options.end()) return Status::Error("unknown option --" + name + " (see --help)");
    if (it->value_name.empty()) {
      if (value) return Status::Error("--" + name + " takes no value, got \"" + *value + "\"");
      args.values_[name] = "true";
      continue;
    }
    if (!value) {
      if (i + 1 >= argc) return Status::Error("--" + name + " needs a value " + it->value_name);
      value = argv[++i];
    }
    // Given twice, one of the two would be ignored without a word.
    if (const auto seen = args.values_.find(name); seen != args.values_.end())
      return Status::Error("--" + name + " given twice (\"" + seen->second + "\" and \"" + *value + "\"); give it once");
    args.values_[name] = *value;
  }
  return args;
}

std::optional<std::string> CliArgs::Get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string CliArgs::GetOr(const std::string& name, const std::string& fallback) const {
  return Get(name).value_or(fallback);
}

Result<double> ParseNumber(const std::string& text) {
  double out = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  if (ec != std::errc() || ptr != text.data() + text.size() || !std::isfinite(out))
    return Status::Error("expected a number, got \"" + text + "\"");
  return out;
}

Result<long long> ParseInteger(const std::string& text) {
  long long out = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  if (ec != std::errc() || ptr != text.data() + text.size()) return Status::Error("expected an integer, got \"" + text + "\"");
  return out;
}

Result<long long> ParseInteger(const std::string& text, long long min, long long max) {
  auto v = ParseInteger(text);
  if (!v.ok() || (*v >= min && *v <= max)) return v;
  return Status::Error("expected an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "], got \"" + text +
                       "\"");
}

Result<double> CliArgs::GetDouble(const std::string& name, double fallback) const {
  const auto v = Get(name);
  if (!v) return fallback;
  auto out = ParseNumber(*v);
  if (!out.ok()) return Status::Error("--" + name + ": " + out.message());
  return out;
}

Result<long long> CliArgs::GetInt(const std::string& name, long long fallback) const {
  return GetInt(name, fallback, std::numeric_limits<long long>::min(), std::numeric_limits<long long>::max());
}

Result<long long> CliArgs::GetInt(const std::string& name, long long fallback, long long min, long long max) const {
  const auto v = Get(name);
  if (!v) return fallback;
  auto out = ParseInteger(*v, min, max);
  if (!out.ok()) return Status::Error("--" + name + ": " + out.message());
  return out;
}

std::string FormatOptions(const std::vector<CliOption>& options) {
  size_t width = 0;
  std::vector<std::string> heads;
  for (const auto& o : options) {
    heads.push_back("--" + o.name + (o.value_name.empty() ? "" : " " + o.value_name));
    width = std::max(width, heads.back().size());
  }
  std::string out;
  for (size_t i = 0; i < options.size(); ++i) {
    out += "  " + heads[i] + std::string(width - heads[i].size() + 2, ' ') + options[i].help;
    if (!options[i].default_value.empty()) out += " (default: " + options[i].default_value + ")";
    out += "\n";
  }
  return out;
}

}  // namespace sonomap
