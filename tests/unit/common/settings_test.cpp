// The typed settings table: defaults are the bound fields' values, the
// layers apply file < environment < flag, and every error names where the
// value came from and the value. A prefix of the tests' own keeps the
// environment of whoever runs them out.

#include "common/settings.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "tests/test_dir.h"

namespace sonomap {
namespace {

constexpr char kPrefix[] = "SONOMAPSETTINGSTEST";

struct Fields {
  std::string name = "lab";
  std::optional<std::string> key;
  int threads = 2;
  double timeout_s = 1.5;
  std::string mode = "normal";
  bool insecure = false;
};

std::vector<Setting> Table(Fields& f) {
  return {TextSetting("name", "NAME", "the name", &f.name),
          OptionalTextSetting("key", "FILE", "a key", &f.key, "none (open)"),
          IntegerSetting("threads", "N", "threads", &f.threads, 1, 8),
          NumberSetting("timeout", "S", "seconds", &f.timeout_s, 0.1, 60),
          ChoiceSetting("mode", "how", &f.mode, {"normal", "full"}),
          SwitchSetting("insecure", "allow it", &f.insecure),
          CommandSetting("config", "FILE", "settings file"),
          CommandSetting("help", "", "this help")};
}

class SettingsTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = ::sonomap::testing::FreshTestDir("settings"); }
  void TearDown() override {
    for (const char* v : {"NAME", "THREADS", "MODE", "INSECURE", "CONFIG"})
      unsetenv((std::string(kPrefix) + "_" + v).c_str());
    std::filesystem::remove_all(dir_);
  }
  Result<LoadedSettings> Load(Fields& f, std::vector<std::string> words) {
    words.insert(words.begin(), "program");
    std::vector<char*> argv;
    for (auto& w : words) argv.push_back(w.data());
    table_ = Table(f);
    return LoadSettings(table_, static_cast<int>(argv.size()), argv.data(), kPrefix);
  }
  std::string File(const std::string& text) {
    const std::string path = (dir_ / "settings.conf").string();
    std::ofstream(path) << text;
    return path;
  }
  std::filesystem::path dir_;
  std::vector<Setting> table_;
};

TEST_F(SettingsTest, DefaultsAreTheFieldsValues) {
  Fields f;
  f.threads = 3;
  const auto help = SettingsHelp(Table(f));
  EXPECT_NE(help.find("--threads N"), std::string::npos) << help;
  EXPECT_NE(help.find("(default: 3)"), std::string::npos) << help;
  EXPECT_NE(help.find("(default: 1.5)"), std::string::npos) << help;
  EXPECT_EQ(help.find("none (open)"), std::string::npos) << help;  // a described default is the help text's to tell
  const auto loaded = Load(f, {});
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_EQ(f.threads, 3);
  EXPECT_FALSE(f.key.has_value());
  EXPECT_EQ(loaded->origins.Of("threads"), "");
}

TEST_F(SettingsTest, FileThenEnvironmentThenFlags) {
  Fields f;
  const std::string path = File("# a comment\nname: \"from-file\"\nthreads: 4\nmode: full\ninsecure: yes\n\ntimeout: 2\n");
  setenv((std::string(kPrefix) + "_THREADS").c_str(), "5", 1);
  const auto loaded = Load(f, {"--config", path, "--timeout=3", "extra"});
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_EQ(f.name, "from-file");  // the quotes are not part of it
  EXPECT_EQ(f.threads, 5);         // the environment beats the file
  EXPECT_DOUBLE_EQ(f.timeout_s, 3);  // a flag beats both
  EXPECT_EQ(f.mode, "full");
  EXPECT_TRUE(f.insecure);
  EXPECT_EQ(loaded->positional, std::vector<std::string>{"extra"});
  EXPECT_EQ(loaded->origins.Of("name"), "--config " + path + ": line 2: ");
  EXPECT_EQ(loaded->origins.Of("threads"), std::string(kPrefix) + "_THREADS: ");
  EXPECT_EQ(loaded->origins.Of("timeout"), "");
  // $PREFIX_CONFIG names the file when the flag does not; --help is a command.
  Fields g;
  setenv((std::string(kPrefix) + "_CONFIG").c_str(), path.c_str(), 1);
  unsetenv((std::string(kPrefix) + "_THREADS").c_str());
  const auto again = Load(g, {});
  ASSERT_TRUE(again.ok()) << again.message();
  EXPECT_EQ(g.threads, 4);
  // --help answers from the table alone, even beside a bad value.
  Fields h;
  setenv((std::string(kPrefix) + "_THREADS").c_str(), "lots", 1);
  const auto help = Load(h, {"--help"});
  ASSERT_TRUE(help.ok()) << help.message();
  EXPECT_TRUE(help->Command("help"));
  EXPECT_EQ(h.threads, 2);
  // Only the winning value is read: a flag mends a bad variable.
  Fields m;
  const auto mended = Load(m, {"--threads", "3"});
  ASSERT_TRUE(mended.ok()) << mended.message();
  EXPECT_EQ(m.threads, 3);
}

TEST_F(SettingsTest, ErrorsNameWhereTheValueCameFromAndTheValue) {
  const auto error = [&](std::vector<std::string> words) {
    Fields f;
    const auto loaded = Load(f, std::move(words));
    return loaded.ok() ? std::string("(loaded)") : loaded.message();
  };
  EXPECT_EQ(error({"--threads", "9"}), "--threads: expected an integer in [1, 8], got \"9\"");
  EXPECT_EQ(error({"--threads", "two"}), "--threads: expected an integer, got \"two\"");
  EXPECT_EQ(error({"--timeout", "inf"}), "--timeout: expected a number, got \"inf\"");
  EXPECT_EQ(error({"--timeout", "0"}), "--timeout: expected a number in [0.1, 60], got \"0\"");
  EXPECT_EQ(error({"--mode", "fast"}), "--mode: expected normal or full, got \"fast\"");
  EXPECT_EQ(error({"--colour", "red"}), "unknown option --colour (see --help)");
  setenv((std::string(kPrefix) + "_INSECURE").c_str(), "maybe", 1);
  EXPECT_EQ(error({}), std::string(kPrefix) + "_INSECURE: --insecure: expected true or false, got \"maybe\"");
  unsetenv((std::string(kPrefix) + "_INSECURE").c_str());
  std::string path = File("name: x\nthreads: 0\n");
  EXPECT_EQ(error({"--config", path}), "--config " + path + ": line 2: --threads: expected an integer in [1, 8], got \"0\"");
  path = File("colour: red\n");
  EXPECT_EQ(error({"--config", path}), "--config: " + path + ": line 1: unknown setting \"colour\" (the names are those of --help)");
  path = File("help: true\n");
  EXPECT_EQ(error({"--config", path}), "--config: " + path + ": line 1: \"help\" cannot be set here");
  path = File("name: a\nname: b\n");
  EXPECT_EQ(error({"--config", path}), "--config: " + path + ": line 2: \"name\" is set twice");
  path = File("just words\n");
  EXPECT_EQ(error({"--config", path}), "--config: " + path + ": line 1: expected `name: value`");
  EXPECT_EQ(error({"--config", dir_.string()}), "--config: " + dir_.string() + ": not a file");
}

TEST_F(SettingsTest, TheMarkdownTableHasARowPerSetting) {
  Fields f;
  const auto table = SettingsMarkdown(Table(f), kPrefix);
  EXPECT_NE(table.find("| `--name NAME` | `SONOMAPSETTINGSTEST_NAME` | `name:` | `lab` |\n"), std::string::npos) << table;
  EXPECT_NE(table.find("| `--key FILE` | `SONOMAPSETTINGSTEST_KEY` | `key:` | none (open) |\n"), std::string::npos) << table;
  EXPECT_NE(table.find("| `--mode normal\\|full` | `SONOMAPSETTINGSTEST_MODE` | `mode:` | normal |\n"), std::string::npos) << table;
  EXPECT_NE(table.find("| `--insecure` | `SONOMAPSETTINGSTEST_INSECURE=true` | `insecure: true` | off |\n"), std::string::npos) << table;
  EXPECT_NE(table.find("| `--config FILE` | `SONOMAPSETTINGSTEST_CONFIG` | – | none |\n"), std::string::npos) << table;
  EXPECT_EQ(table.find("--help"), std::string::npos) << table;
}

}  // namespace
}  // namespace sonomap
