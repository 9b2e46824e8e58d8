#include "common/settings.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

namespace sonomap {

namespace {

std::string Quoted(const std::string& text) { return "\"" + text + "\""; }

std::string Trim(const std::string& v) {
  const auto b = v.find_first_not_of(" \t\r"), e = v.find_last_not_of(" \t\r");
  return b == std::string::npos ? std::string() : v.substr(b, e - b + 1);
}

// "a", "a or b", "a, b or c".
std::string OneOf(const std::vector<std::string>& choices) {
  std::string out;
  for (size_t i = 0; i < choices.size(); ++i)
    out += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + choices[i];
  return out;
}

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", v);
  return text;
}

}  // namespace

Setting TextSetting(std::string name, std::string value_name, std::string help, std::string* field) {
  Setting s{std::move(name), std::move(value_name), Setting::Kind::kText, std::move(help), *field, false, {}};
  s.apply = [field](const std::string& text) {
    *field = text;
    return OkStatus();
  };
  return s;
}

Setting OptionalTextSetting(std::string name, std::string value_name, std::string help,
                            std::optional<std::string>* field, std::string none) {
  Setting s{std::move(name), std::move(value_name), Setting::Kind::kText, std::move(help), field->value_or(none), false, {}};
  s.default_described = !field->has_value() && !none.empty();
  s.apply = [field](const std::string& text) {
    *field = text;
    return OkStatus();
  };
  return s;
}

Setting IntegerSetting(std::string name, std::string value_name, std::string help, long long current, long long min,
                       long long max, std::function<void(long long)> store) {
  Setting s{std::move(name), std::move(value_name), Setting::Kind::kInteger, std::move(help), std::to_string(current), false, {}};
  s.apply = [min, max, store = std::move(store)](const std::string& text) {
    auto v = ParseInteger(text, min, max);
    if (!v.ok()) return v.status();
    store(*v);
    return OkStatus();
  };
  return s;
}

Setting NumberSetting(std::string name, std::string value_name, std::string help, double* field, double min, double max) {
  Setting s{std::move(name), std::move(value_name), Setting::Kind::kNumber, std::move(help), Number(*field), false, {}};
  s.apply = [field, min, max](const std::string& text) {
    auto v = ParseNumber(text);
    if (!v.ok()) return v.status();
    if (!(*v >= min && *v <= max))
      return Status::Error("expected a number in [" + Number(min) + ", " + Number(max) + "], got " + Quoted(text));
    *field = *v;
    return OkStatus();
  };
  return s;
}

Setting ChoiceSetting(std::string name, std::string help, std::string* field, std::vector<std::string> choices) {
  std::string value_name;
  for (const auto& c : choices) value_name += (value_name.empty() ? "" : "|") + c;
  Setting s{std::move(name), std::move(value_name), Setting::Kind::kChoice, std::move(help), *field, false, {}};
  s.apply = [field, choices = std::move(choices)](const std::string& text) {
    if (std::find(choices.begin(), choices.end(), text) == choices.end())
      return Status::Error("expected " + OneOf(choices) + ", got " + Quoted(text));
    *field = text;
    return OkStatus();
  };
  return s;
}

Setting SwitchSetting(std::string name, std::string help, bool* field) {
  Setting s{std::move(name), "", Setting::Kind::kSwitch, std::move(help), *field ? "on" : "off", false, {}};
  s.apply = [field](const std::string& text) {
    if (text == "true" || text == "1" || text == "yes") *field = true;
    else if (text == "false" || text == "0" || text == "no") *field = false;
    else return Status::Error("expected true or false, got " + Quoted(text));
    return OkStatus();
  };
  return s;
}

Setting CommandSetting(std::string name, std::string value_name, std::string help) {
  return {std::move(name), std::move(value_name), Setting::Kind::kCommand, std::move(help), "", false, {}};
}

std::string SettingOrigins::Of(const std::string& name) const {
  const auto it = origins_.find(name);
  return it == origins_.end() ? std::string() : it->second;
}

bool LoadedSettings::Command(const std::string& name) const {
  return std::find(commands.begin(), commands.end(), name) != commands.end();
}

std::string SettingVariable(const std::string& env_prefix, const std::string& name) {
  std::string v = env_prefix + "_";
  for (char c : name) v += c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return v;
}

Result<LoadedSettings> LoadSettings(const std::vector<Setting>& table, int argc, char** argv,
                                    const std::string& env_prefix, const std::string& config_setting) {
  std::vector<CliOption> options;
  for (const auto& s : table) options.push_back({s.name, s.value_name, s.help, s.default_text});
  auto args = CliArgs::Parse(argc, argv, 1, options);
  if (!args.ok()) return args.status();
  LoadedSettings loaded;
  loaded.positional = args->positional();
  const auto find = [&](const std::string& name) {
    return std::find_if(table.begin(), table.end(), [&](const Setting& s) { return s.name == name; });
  };
  // Each setting's winning value and where it came from: a later layer
  // replaces an earlier one's, which is then never read (a flag mends a bad
  // variable), so only the winners are checked and applied, at the end.
  std::map<std::string, std::pair<std::string, std::string>> chosen;
  const auto choose = [&](const Setting& s, std::string text, std::string origin) {
    chosen[s.name] = {std::move(text), std::move(origin)};
  };

  // A command (--help, --version) answers from the table alone: a bad value
  // in the file or the environment must not hide the help that explains it.
  for (const auto& s : table)
    if (s.kind == Setting::Kind::kCommand && s.name != config_setting && args->Has(s.name)) loaded.commands.push_back(s.name);
  if (!loaded.commands.empty()) return loaded;

  // 1. The file.
  if (!config_setting.empty()) {
    loaded.config_file = args->Get(config_setting);
    const std::string variable = SettingVariable(env_prefix, config_setting);
    if (!loaded.config_file)
      if (const char* e = std::getenv(variable.c_str()); e && *e) loaded.config_file = e;
  }
  if (loaded.config_file) {
    const std::string& path = *loaded.config_file;
    const std::string flag = "--" + config_setting;
    std::error_code fs_error;
    if (!std::filesystem::is_regular_file(path, fs_error)) return Status::Error(flag + ": " + path + ": not a file");
    std::ifstream in(path);
    if (!in) return Status::Error(flag + ": " + path + ": cannot open");
    std::set<std::string> seen;
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
      if (Trim(line).empty()) continue;
      // The file's own faults name it as --config: FILE: line N; a value's
      // fault, as the value's origin: --config FILE: line N: --name: ...
      const std::string at = flag + ": " + path + ": line " + std::to_string(n) + ": ";
      const std::string origin = flag + " " + path + ": line " + std::to_string(n) + ": ";
      if (line.find('\0') != std::string::npos) return Status::Error(at + "not a text file");
      const auto colon = line.find(':');
      if (colon == std::string::npos) return Status::Error(at + "expected `name: value`");
      const std::string name = Trim(line.substr(0, colon));
      std::string value = Trim(line.substr(colon + 1));
      // `db: "q.db"` is q.db, as in YAML: the quotes are not part of it.
      if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') && value.back() == value.front())
        value = value.substr(1, value.size() - 2);
      const auto setting = find(name);
      if (setting == table.end()) return Status::Error(at + "unknown setting " + Quoted(name) + " (the names are those of --help)");
      if (setting->kind == Setting::Kind::kCommand) return Status::Error(at + Quoted(name) + " cannot be set here");
      if (!seen.insert(name).second) return Status::Error(at + Quoted(name) + " is set twice");
      choose(*setting, value, origin);
    }
  }
  // 2. The environment.
  for (const auto& s : table) {
    if (s.kind == Setting::Kind::kCommand) continue;
    const std::string variable = SettingVariable(env_prefix, s.name);
    if (const char* value = std::getenv(variable.c_str()); value && *value) choose(s, value, variable + ": ");
  }
  // 3. The command line.
  // (the config file was read above; other commands returned early)
  for (const auto& s : table)
    if (s.kind != Setting::Kind::kCommand && args->Has(s.name))
      choose(s, s.kind == Setting::Kind::kSwitch ? "true" : *args->Get(s.name), "");
  for (const auto& s : table) {
    const auto it = chosen.find(s.name);
    if (it == chosen.end()) continue;
    const auto& [text, origin] = it->second;
    if (const Status applied = s.apply(text); !applied.ok()) return Status::Error(origin + "--" + s.name + ": " + applied.message());
    loaded.origins.Set(s.name, origin);
  }
  return loaded;
}

std::string SettingsHelp(const std::vector<Setting>& table) {
  std::vector<CliOption> options;
  for (const auto& s : table)
    options.push_back({s.name, s.value_name, s.help,
                       s.kind == Setting::Kind::kSwitch || s.default_described ? "" : s.default_text});
  return FormatOptions(options);
}

std::string SettingsMarkdown(const std::vector<Setting>& table, const std::string& env_prefix,
                             const std::string& config_setting) {
  const auto cell = [](std::string text) {  // a | inside a table cell
    std::string out;
    for (char c : text) out += c == '|' ? std::string("\\|") : std::string(1, c);
    return out;
  };
  std::string out = "| flag | environment | config file | default |\n|---|---|---|---|\n";
  for (const auto& s : table) {
    if (s.kind == Setting::Kind::kCommand && s.name != config_setting) continue;
    const std::string variable = SettingVariable(env_prefix, s.name);
    const std::string flag = "`--" + s.name + (s.value_name.empty() ? "" : " " + cell(s.value_name)) + "`";
    const std::string env = "`" + variable + (s.kind == Setting::Kind::kSwitch ? "=true" : "") + "`";
    const std::string file = s.kind == Setting::Kind::kCommand ? "–"
                       : "`" + s.name + ":" + (s.kind == Setting::Kind::kSwitch ? " true" : "") + "`";
    const std::string shown = s.default_text.empty()                             ? "none"
                              : s.kind == Setting::Kind::kText && !s.default_described ? "`" + cell(s.default_text) + "`"
                                                                                      : cell(s.default_text);
    out += "| " + flag + " | " + env + " | " + file + " | " + shown + " |\n";
  }
  return out;
}

}  // namespace sonomap
