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

}  // namespace
}  // namespace sonomap::wire
