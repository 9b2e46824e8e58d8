#include "wire/frame_file.h"

#include <gtest/gtest.h>

#include <google/protobuf/util/delimited_message_util.h>

#include <filesystem>
#include <fstream>

#include "tests/test_dir.h"
#include "wire/sensor_conversions.h"

namespace sonomap::wire {
namespace {

namespace fs = std::filesystem;

// A frames file as an agent of each version wrote it: its first line, then
// one Frame whose scan holds its powers in that version's form.
std::string WriteFile(const fs::path& dir, const char* magic, const v1::AudioScan& scan) {
  static int files = 0;
  const std::string path = (dir / ("file-" + std::to_string(++files) + ".frames")).string();
  std::ofstream out(path, std::ios::binary);
  out << magic;
  v1::AgentMessage m;
  *m.mutable_frame()->add_audio_scans() = scan;
  m.mutable_frame()->set_seq(1);
  google::protobuf::util::SerializeDelimitedToOstream(m, &out);
  return path;
}

TEST(FrameFileTest, EveryVersionIsReadAndALaterOneIsRefusedByItsFirstLine) {
  const fs::path dir = ::sonomap::testing::FreshTestDir("frame-file");
  sensor::AudioScan scan;
  for (int i = 0; i < 36; ++i) scan.powers.push_back(static_cast<float>(1e-4 * (2 + std::cos(i * M_PI / 18))));
  const v1::AudioScan changes = sensor::ToProto(scan);  // version 3's form
  v1::AudioScan steps = changes;                        // version 2's
  steps.clear_power_milli_db_step_changes();
  int32_t step = 0;
  for (int32_t change : changes.power_milli_db_step_changes()) steps.add_power_milli_db_steps(step += change);
  v1::AudioScan floats = changes;  // version 1's
  floats.clear_power_milli_db_step_changes();
  for (float p : scan.powers) floats.add_powers(p);

  const std::vector<float> levels = sensor::ScanPowers(changes);
  for (const auto& [magic, form] : {std::pair{kFrameFileMagic, &changes}, {kFrameFileMagicV2, &steps}, {kFrameFileMagicV1, &floats}}) {
    auto reader = FrameFileReader::Open(WriteFile(dir, magic, *form));
    ASSERT_TRUE(reader.ok()) << magic << reader.message();
    v1::AgentMessage m;
    auto more = (*reader)->Next(m);
    ASSERT_TRUE(more.ok() && *more) << magic;
    const std::vector<float> read = sensor::ScanPowers(m.frame().audio_scans(0));
    ASSERT_EQ(read.size(), scan.powers.size()) << magic;
    for (size_t i = 0; i < read.size(); ++i)
      EXPECT_NEAR(read[i], form == &floats ? scan.powers[i] : levels[i], 0) << magic << " azimuth " << i;
  }
  auto later = FrameFileReader::Open(WriteFile(dir, "sonomap-frames/4\n", changes));
  ASSERT_FALSE(later.ok());
  EXPECT_NE(later.message().find("a frames file of a version this agent does not read (it reads sonomap-frames/1 to /3)"),
            std::string::npos)
      << later.message();
  auto other = FrameFileReader::Open(WriteFile(dir, "not-a-frames-fil", changes));
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.message().find("not a frames file"), std::string::npos) << other.message();
  fs::remove_all(dir);
}

// A name ending in .zst writes one zstd stream; readers know it by its
// first bytes, read the same messages, and name a cut or corrupt stream.
TEST(FrameFileTest, ACompressedFileReadsAsThePlainOneAndItsDamageIsNamed) {
  const fs::path dir = ::sonomap::testing::FreshTestDir("frame-file-zst");
  std::vector<v1::AgentMessage> messages;
  for (int seq = 1; seq <= 200; ++seq) {
    sensor::AudioScan scan;
    for (int i = 0; i < 360; ++i) scan.powers.push_back(static_cast<float>(1e-4 * (2 + std::cos(i * M_PI / 180 + seq * 0.01))));
    v1::AgentMessage m;
    *m.mutable_frame()->add_audio_scans() = sensor::ToProto(scan);
    m.mutable_frame()->set_seq(static_cast<uint64_t>(seq));
    messages.push_back(m);
  }
  for (const std::string name : {"plain.frames", "packed.frames.zst"}) {
    auto writer = FrameFileWriter::Create((dir / name).string());
    ASSERT_TRUE(writer.ok()) << writer.message();
    for (const auto& m : messages) ASSERT_TRUE((*writer)->Write(m).ok());
    ASSERT_TRUE((*writer)->Close(/*durable=*/true).ok());
    auto reader = FrameFileReader::Open((dir / name).string());
    ASSERT_TRUE(reader.ok()) << reader.message();
    v1::AgentMessage m;
    for (const auto& expected : messages) {
      auto more = (*reader)->Next(m);
      ASSERT_TRUE(more.ok() && *more) << name << ": " << more.message();
      EXPECT_EQ(m.SerializeAsString(), expected.SerializeAsString()) << name;
    }
    auto end = (*reader)->Next(m);
    EXPECT_TRUE(end.ok() && !*end) << name;
  }
  // Slowly varying scans: the stream is smaller than the plain file.
  EXPECT_LT(fs::file_size(dir / "packed.frames.zst") * 2, fs::file_size(dir / "plain.frames"));
  // Cut in the middle, or corrupted after its first bytes: errors that say so.
  std::ifstream in(dir / "packed.frames.zst", std::ios::binary);
  const std::string packed((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto damaged = [&](const std::string& name, const std::string& bytes) {
    std::ofstream(dir / name, std::ios::binary) << bytes;
    auto reader = FrameFileReader::Open((dir / name).string());
    if (!reader.ok()) return reader.message();
    v1::AgentMessage m;
    while (true) {
      auto more = (*reader)->Next(m);
      if (!more.ok()) return more.message();
      if (!*more) return std::string("read to its end");
    }
  };
  EXPECT_NE(damaged("cut.frames.zst", packed.substr(0, packed.size() / 2)).find("its zstd stream is cut short"), std::string::npos);
  std::string corrupt = packed;
  for (size_t i = 64; i < 128; ++i) corrupt[i] = static_cast<char>(corrupt[i] ^ 0x5a);
  EXPECT_NE(damaged("corrupt.frames.zst", corrupt).find("corrupt"), std::string::npos) << damaged("corrupt.frames.zst", corrupt);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace sonomap::wire
