// The bad-input table (cases.json): every kind of bad input the Bad-input
// issue lists, against the real sonomap-agent on real files. One test per
// case, named after it; each case builds its fixture, runs the binary and
// checks the exit code, the message, and that nothing was overwritten or
// left behind.

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <boost/json.hpp>

#include <array>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "wire/frame_file.h"
#include "tests/run_command.h"
#include "tests/test_dir.h"

namespace {

namespace fs = std::filesystem;
namespace json = boost::json;

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void WriteFile(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

using Output = sonomap::testing::CommandOutput;

Output RunAgent(const std::vector<std::string>& args) {
  std::string command = SONOMAP_AGENT;
  for (const auto& a : args) command += " '" + a + "'";
  return sonomap::testing::RunCommand(command);
}

// "a.b[2].c" -> the value there, created as objects on the way.
json::value& At(json::value& root, const std::string& path) {
  json::value* v = &root;
  size_t i = 0;
  while (i < path.size()) {
    if (path[i] == '.') {
      ++i;
    } else if (path[i] == '[') {
      const size_t close = path.find(']', i);
      v = &v->as_array().at(std::stoul(path.substr(i + 1, close - i - 1)));
      i = close + 1;
    } else {
      const size_t end = path.find_first_of(".[", i);
      v = &v->as_object()[path.substr(i, end == std::string::npos ? std::string::npos : end - i)];
      i = end == std::string::npos ? path.size() : end;
    }
  }
  return *v;
}

// Byte offset of the WAV's data chunk payload.
size_t WavDataOffset(const std::string& wav) {
  size_t at = 12;
  while (at + 8 <= wav.size()) {
    uint32_t size = 0;
    std::memcpy(&size, wav.data() + at + 4, 4);
    if (wav.compare(at, 4, "data") == 0) return at + 8;
    at += 8 + size + (size & 1);
  }
  return std::string::npos;
}

class Fixtures {
 public:
  static const Fixtures& Get() {
    static const Fixtures f;
    return f;
  }
  fs::path dir, scenario, recording, frames;

 private:
  // ctest runs each case in a process of its own: the fixtures are made
  // once per agent binary (keyed by its path and time) and shared, under a
  // lock, by every case.
  Fixtures() {
    const auto stamp = fs::last_write_time(SONOMAP_AGENT).time_since_epoch().count();
    dir = fs::temp_directory_path() /
          ("sonomap_badinput_fixtures_" + std::to_string(std::hash<std::string>{}(SONOMAP_AGENT) ^ static_cast<size_t>(stamp)));
    scenario = "robot_agent/scenarios/room-1src.json";
    recording = dir / "rec";
    frames = dir / "base.frames";
    fs::create_directories(dir);
    const int lock = open((dir / "lock").c_str(), O_RDWR | O_CREAT, 0644);
    flock(lock, LOCK_EX);
    if (!fs::exists(dir / "done")) {
      fs::remove_all(recording);
      const Output rec = RunAgent({"record", "--scenario", scenario.string(), "--out", recording.string(), "--duration", "1.5",
                                   "--quiet", "--force"});
      EXPECT_EQ(rec.code, 0) << rec.text;
      const Output sim = RunAgent({"simulate", "--scenario", scenario.string(), "--duration", "1.5", "--quiet", "--out",
                                   frames.string()});
      EXPECT_EQ(sim.code, 0) << sim.text;
      if (rec.code == 0 && sim.code == 0) WriteFile(dir / "done", "");
    }
    flock(lock, LOCK_UN);
    close(lock);
  }
};

struct Case {
  std::string name;
  json::object spec;
};
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

std::vector<Case> LoadCases() {
  const json::value doc = json::parse(ReadFile("tests/bad_input/cases.json"));
  std::vector<Case> out;
  for (const auto& c : doc.at("cases").as_array()) out.push_back({std::string(c.at("name").as_string()), c.as_object()});
  return out;
}

class BadInputTest : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override { dir_ = ::sonomap::testing::FreshTestDir("badinput"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Expand(std::string s) const {
    for (const auto& [key, value] : {std::pair{"{scenario}", scenario_}, {"{rec}", rec_}, {"{frames}", frames_},
                                     {"{dir}", dir_.string()}, {"{base_rec}", Fixtures::Get().recording.string()}})
      for (size_t at; (at = s.find(key)) != std::string::npos;) s.replace(at, std::strlen(key), value);
    return s;
  }
  void Build(const json::object& spec) {
    const Fixtures& base = Fixtures::Get();
    const std::string fixture(spec.at("fixture").as_string());
    const json::object* change = spec.if_contains("change") ? &spec.at("change").as_object() : nullptr;
    if (const auto* files = spec.if_contains("write"))
      for (const auto& [name, text] : files->as_object()) WriteFile(dir_ / std::string(name), std::string(text.as_string()));
    scenario_ = (dir_ / "scenario.json").string();
    std::string text = ReadFile(base.scenario);
    if (fixture == "scenario" && change && change->if_contains("set")) {
      json::value doc = json::parse(text);
      for (const auto& [path, value] : change->at("set").as_object()) At(doc, std::string(path)) = value;
      text = json::serialize(doc);
    }
    if (fixture == "scenario" && change && change->if_contains("replace")) {
      const auto& r = change->at("replace").as_array();
      const std::string from(r[0].as_string()), to(r[1].as_string());
      ASSERT_NE(text.find(from), std::string::npos) << from;
      text.replace(text.find(from), from.size(), to);
    }
    WriteFile(scenario_, text);
    if (fixture == "recording") {
      rec_ = (dir_ / "rec").string();
      fs::copy(base.recording, rec_, fs::copy_options::recursive);
      if (change) ChangeRecording(*change);
    }
    if (fixture == "frames") {
      frames_ = (dir_ / "f.frames").string();
      fs::copy(base.frames, frames_);
      if (change) ChangeFrames(*change);
    }
  }
  void ChangeRecording(const json::object& change) {
    const fs::path rec(rec_);
    if (const auto* meta = change.if_contains("meta")) {
      json::value doc = json::parse(ReadFile(rec / "meta.json"));
      for (const auto& [path, value] : meta->as_object()) At(doc, std::string(path)) = value;
      WriteFile(rec / "meta.json", json::serialize(doc));
    }
    if (const auto* r = change.if_contains("meta_text")) {  // a textual change, for what a JSON value cannot hold
      std::string text = ReadFile(rec / "meta.json");
      const std::string from(r->as_array()[0].as_string()), to(r->as_array()[1].as_string());
      ASSERT_NE(text.find(from), std::string::npos) << from;
      text.replace(text.find(from), from.size(), to);
      WriteFile(rec / "meta.json", text);
    }
    if (const auto* t = change.if_contains("truncate"))
      fs::resize_file(rec / std::string(t->as_array()[0].as_string()), static_cast<uintmax_t>(t->as_array()[1].to_number<int64_t>()));
    if (change.if_contains("empty_wav")) {
      // A valid float WAV header of the same shape, with no samples.
      const uint16_t channels = 16, format = 3, bits = 32;
      const uint32_t rate = 48000, byte_rate = rate * channels * 4, fmt_size = 16, data_size = 0, riff_size = 36;
      const uint16_t align = channels * 4;
      std::string h = "RIFF";
      h.append(reinterpret_cast<const char*>(&riff_size), 4).append("WAVEfmt ");
      h.append(reinterpret_cast<const char*>(&fmt_size), 4).append(reinterpret_cast<const char*>(&format), 2);
      h.append(reinterpret_cast<const char*>(&channels), 2).append(reinterpret_cast<const char*>(&rate), 4);
      h.append(reinterpret_cast<const char*>(&byte_rate), 4).append(reinterpret_cast<const char*>(&align), 2);
      h.append(reinterpret_cast<const char*>(&bits), 2).append("data").append(reinterpret_cast<const char*>(&data_size), 4);
      WriteFile(rec / "audio.wav", h);
    }
    if (const auto* n = change.if_contains("nan_sample")) {
      std::string wav = ReadFile(rec / "audio.wav");
      const size_t data = WavDataOffset(wav);
      ASSERT_NE(data, std::string::npos);
      const uint32_t nan_bits = 0x7fc00000;
      std::memcpy(wav.data() + data + 4 * static_cast<size_t>(n->to_number<int64_t>()), &nan_bits, 4);
      WriteFile(rec / "audio.wav", wav);
    }
    if (const auto* c = change.if_contains("csv")) {
      const auto& a = c->as_array();
      const fs::path file = rec / std::string(a[0].as_string());
      std::istringstream in(ReadFile(file));
      std::string out, line;
      for (int64_t n = 1; std::getline(in, line); ++n) {
        if (n == a[1].to_number<int64_t>()) {
          std::vector<std::string> cells;
          std::stringstream row(line);
          for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
          cells.at(static_cast<size_t>(a[2].to_number<int64_t>())) = std::string(a[3].as_string());
          line.clear();
          for (size_t i = 0; i < cells.size(); ++i) line += (i ? "," : "") + cells[i];
        }
        out += line + "\n";
      }
      WriteFile(file, out);
    }
    if (const auto* k = change.if_contains("keep_lines")) {
      const auto& a = k->as_array();
      const fs::path file = rec / std::string(a[0].as_string());
      std::istringstream in(ReadFile(file));
      std::string out, line;
      for (int64_t n = 0; n < a[1].to_number<int64_t>() && std::getline(in, line); ++n) out += line + "\n";
      WriteFile(file, out);
    }
  }
  void ChangeFrames(const json::object& change) {
    const auto size = static_cast<int64_t>(fs::file_size(frames_));
    if (const auto* cut = change.if_contains("cut_bytes")) fs::resize_file(frames_, static_cast<uintmax_t>(size - cut->to_number<int64_t>()));
    if (change.if_contains("drop_last_message")) {
      int64_t last_offset = 0;
      {
        auto reader = sonomap::wire::FrameFileReader::Open(frames_);
        ASSERT_TRUE(reader.ok());
        sonomap::v1::AgentMessage m;
        while (true) {
          auto more = (*reader)->Next(m);
          ASSERT_TRUE(more.ok()) << more.message();
          if (!*more) break;
          last_offset = (*reader)->offset();
        }
      }
      fs::resize_file(frames_, static_cast<uintmax_t>(last_offset));
    }
    if (const auto* g = change.if_contains("garble_middle")) {
      std::string bytes = ReadFile(frames_);
      const size_t n = static_cast<size_t>(g->to_number<int64_t>());
      std::memset(bytes.data() + bytes.size() / 2, 0xff, n);
      WriteFile(frames_, bytes);
    }
  }
  fs::path dir_;
  std::string scenario_, rec_, frames_;
};

TEST_P(BadInputTest, IsOneClearMessageAndTouchesNothing) {
  const json::object& spec = GetParam().spec;
  Build(spec);
  if (HasFatalFailure()) return;
  std::vector<std::pair<std::string, std::string>> intact;
  if (const auto* paths = spec.if_contains("intact"))
    for (const auto& p : paths->as_array()) {
      const std::string path = Expand(std::string(p.as_string()));
      intact.emplace_back(path, ReadFile(path));
    }
  std::vector<std::string> args;
  for (const auto& a : spec.at("args").as_array()) args.push_back(Expand(std::string(a.as_string())));
  const Output out = RunAgent(args);
  EXPECT_EQ(out.code, spec.at("exit").to_number<int>()) << out.text;
  const std::string says = Expand(std::string(spec.at("says").as_string()));
  EXPECT_NE(out.text.find(says), std::string::npos) << "expected \"" << says << "\" in:\n" << out.text;
  EXPECT_EQ(out.text.find("terminate called"), std::string::npos) << out.text;
  for (const auto& [path, before] : intact) EXPECT_TRUE(ReadFile(path) == before) << path << " was changed";
  if (const auto* paths = spec.if_contains("absent")) {
    for (const auto& p : paths->as_array()) {
      EXPECT_FALSE(fs::exists(Expand(std::string(p.as_string())))) << p;
    }
  }
  // Nothing half-written is left behind (outputs are renamed into place).
  for (const auto& e : fs::recursive_directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().rfind(".partial-", 0), std::string::npos) << e.path();
}

std::string CaseName(const ::testing::TestParamInfo<Case>& info) {
  std::string name;
  for (char c : info.param.name) name += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  return name;
}

INSTANTIATE_TEST_SUITE_P(Cases, BadInputTest, ::testing::ValuesIn(LoadCases()), CaseName);

}  // namespace
