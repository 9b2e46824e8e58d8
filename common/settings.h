#pragma once
// A program's settings as one typed table: each setting's name, kind,
// range or choices, help, default and the field it writes. From the table
// come the command-line flags (--NAME), the --config file's keys
// (`NAME: value` lines), the environment variables (PREFIX_NAME, '-' as
// '_'), --help and the README's table, so that a default is written once:
// it is the bound field's value when the table is built.
//
// The layers, the later winning: the --config file (or $PREFIX_CONFIG),
// then the environment, then the command line; only the winning value is
// read, so a flag mends a bad variable. A bad value's error names
// where it came from and the value: "SONOMAP_THREADS: --threads: expected
// an integer in [1, 256], got \"0\"", "--config FILE: line 3: ...".

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/cli.h"
#include "common/status.h"

namespace sonomap {

struct Setting {
  enum class Kind {
    kText,     // any string
    kInteger,  // within [min, max]
    kNumber,   // finite, within [min, max]
    kChoice,   // one of `choices`
    kSwitch,   // a flag without a value; `true`/`false` in the file and the environment
    kCommand,  // --help, --version, --config: the command line only, nothing bound
  };
  std::string name;        // "max-connections"
  std::string value_name;  // "N" in "--max-connections N"; empty for a switch or command
  Kind kind = Kind::kText;
  std::string help;
  std::string default_text;  // as --help and the README show it; empty: none
  bool default_described = false;  // default_text says what no value means (the README shows it, --help's text does)
  // Checks `text` and stores it in the bound field; the error says what was
  // expected and what came ("expected an integer in [1, 256], got \"0\"").
  std::function<Status(const std::string& text)> apply;
};

// Constructors that bind a field; the default shown is the field's value now.
Setting TextSetting(std::string name, std::string value_name, std::string help, std::string* field);
// Unset unless given; `none` says what no value means ("loopback only").
Setting OptionalTextSetting(std::string name, std::string value_name, std::string help,
                            std::optional<std::string>* field, std::string none = "");
Setting IntegerSetting(std::string name, std::string value_name, std::string help, long long current, long long min,
                       long long max, std::function<void(long long)> store);
template <class T>
Setting IntegerSetting(std::string name, std::string value_name, std::string help, T* field, long long min, long long max) {
  return IntegerSetting(std::move(name), std::move(value_name), std::move(help), static_cast<long long>(*field), min, max,
                        [field](long long v) { *field = static_cast<T>(v); });
}
Setting NumberSetting(std::string name, std::string value_name, std::string help, double* field, double min, double max);
Setting ChoiceSetting(std::string name, std::string help, std::string* field, std::vector<std::string> choices);
Setting SwitchSetting(std::string name, std::string help, bool* field);
Setting CommandSetting(std::string name, std::string value_name, std::string help);

// Where each setting's value came from, for errors found after loading
// (a --listen that parses but names no port, a --web without index.html).
class SettingOrigins {
 public:
  // "" (the command line, or the default), "SONOMAP_DB: " or
  // "--config FILE: line 3: ": a prefix for an error about `name`.
  std::string Of(const std::string& name) const;
  void Set(const std::string& name, std::string prefix) { origins_[name] = std::move(prefix); }

 private:
  std::map<std::string, std::string> origins_;
};

struct LoadedSettings {
  std::vector<std::string> positional;
  std::vector<std::string> commands;  // the kCommand settings given (--help, --version)
  std::optional<std::string> config_file;
  SettingOrigins origins;
  bool Command(const std::string& name) const;
};

// Applies the layers to the table's fields. `config_setting` names the
// kCommand setting that names the file ("config"), its variable being
// PREFIX_CONFIG; empty: no file. When another command is given (--help,
// --version), it is returned alone and no layer is applied: the help shows
// even when a value in the file or the environment is bad.
Result<LoadedSettings> LoadSettings(const std::vector<Setting>& table, int argc, char** argv,
                                    const std::string& env_prefix, const std::string& config_setting = "config");

// "SONOMAP_MAX_CONNECTIONS" for "max-connections".
std::string SettingVariable(const std::string& env_prefix, const std::string& name);
// The table as --help's aligned lines.
std::string SettingsHelp(const std::vector<Setting>& table);
// The table as Markdown: | flag | environment | config file | default |.
std::string SettingsMarkdown(const std::vector<Setting>& table, const std::string& env_prefix,
                             const std::string& config_setting = "config");

}  // namespace sonomap
