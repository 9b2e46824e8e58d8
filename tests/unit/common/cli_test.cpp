#include "common/cli.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include "common/log.h"
#include "common/output_file.h"
#include "tests/test_dir.h"

namespace sonomap {
namespace {

const std::vector<CliOption> kOptions = {
    {"out", "DIR", "output", ""}, {"seconds", "S", "duration", "10"}, {"quiet", "", "no progress", ""}};

Result<CliArgs> Parse(std::vector<std::string> words) {
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  return CliArgs::Parse(static_cast<int>(argv.size()), argv.data(), 0, kOptions);
}

TEST(CliTest, ParsesValuesFlagsAndPositionals) {
  const auto args = Parse({"--out", "d", "--seconds=2.5", "--quiet", "extra"});
  ASSERT_TRUE(args.ok()) << args.message();
  EXPECT_EQ(args->GetOr("out", ""), "d");
  EXPECT_DOUBLE_EQ(*args->GetDouble("seconds", 0), 2.5);
  EXPECT_TRUE(args->Has("quiet"));
  ASSERT_EQ(args->positional().size(), 1u);
  EXPECT_EQ(args->positional()[0], "extra");
}

TEST(CliTest, ErrorsNameTheOptionAndValue) {
  auto args = Parse({"--colour", "red"});
  ASSERT_FALSE(args.ok());
  EXPECT_EQ(args.message(), "unknown option --colour (see --help)");
  args = Parse({"--out"});
  ASSERT_FALSE(args.ok());
  EXPECT_EQ(args.message(), "--out needs a value DIR");
  args = Parse({"--seconds", "ten"});
  ASSERT_TRUE(args.ok());
  const auto seconds = args->GetDouble("seconds", 1);
  ASSERT_FALSE(seconds.ok());
  EXPECT_EQ(seconds.message(), "--seconds: expected a number, got \"ten\"");
}

TEST(CliTest, AnOptionGivenTwiceIsRefused) {
  const auto args = Parse({"--out", "a", "--out=b"});
  ASSERT_FALSE(args.ok());
  EXPECT_EQ(args.message(), "--out given twice (\"a\" and \"b\"); give it once");
}

// Outputs are regular files: never a device or a FIFO (renaming onto one
// replaces the node), and two outputs of one command are never one file.
TEST(OutputFileTest, SpecialFilesAndOneFileTwiceAreRefused) {
  const std::filesystem::path dir = ::sonomap::testing::FreshTestDir("outputs");
  const std::string fifo = (dir / "pipe").string();
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(CheckOutputFile("--out", fifo, {}).message(), "--out: " + fifo + " is a FIFO; outputs are written only as regular files");
  EXPECT_EQ(CheckOutputPath("--out", "/dev/null", {}).message(),
            "--out: /dev/null is a character device; outputs are written only as regular files");
  const std::string file = (dir / "a.csv").string(), link = (dir / "b.csv").string();
  std::ofstream(file) << "x";
  std::filesystem::create_symlink(file, link);
  EXPECT_EQ(CheckDistinctOutputs({{"--out", file}, {"--plot", link}}).message(),
            "--plot: " + link + " is the same file as --out " + file + "; give each output its own path");
  EXPECT_EQ(CheckDistinctOutputs({{"--out", (dir / "x.png").string()}, {"--plot", (dir / "./x.png").string()}}).ok(), false);
  EXPECT_TRUE(CheckDistinctOutputs({{"--out", file}, {"--plot", (dir / "c.png").string()}, {"--spool", ""}}).ok());
  // An input under another name (a hard link) is still the input.
  const std::string hard = (dir / "hard.frames").string();
  std::filesystem::create_hard_link(file, hard);
  EXPECT_EQ(CheckOutputFile("--out", hard, {file}).message(), "--out: " + hard + " would overwrite the input " + file);
  // A link to a file that does not exist yet (the spool, made later), by a relative target.
  const std::string spool = (dir / "sp.db").string(), dangling = (dir / "out.frames").string();
  std::filesystem::create_symlink("sp.db", dangling);
  EXPECT_FALSE(CheckDistinctOutputs({{"--out", dangling}, {"--spool", spool}}).ok());
  std::filesystem::remove_all(dir);
}

// A flood of one event is cut to 20 lines a second; what was dropped is said
// with the next line of a later second; other events are not held back.
TEST(LogTest, OneEventFloodIsCutAndCounted) {
  LogRateLimit limit;
  int64_t suppressed = -1;
  int written = 0;
  for (int i = 0; i < 2000; ++i) written += limit.Admit("bad_hello", 1000 + i / 2, suppressed) ? 1 : 0;  // 2000 in 1 s
  EXPECT_EQ(written, LogRateLimit::kLinesPerSecond);
  EXPECT_TRUE(limit.Admit("storage_error", 1500, suppressed));
  EXPECT_EQ(suppressed, 0);
  EXPECT_TRUE(limit.Admit("bad_hello", 2100, suppressed));
  EXPECT_EQ(suppressed, 2000 - LogRateLimit::kLinesPerSecond);
}

// Integers are parsed strictly: no trailing characters, and a stated range
// (4294967306 no longer wraps to 10, -5 is not "the default").
TEST(CliTest, IntegersAreStrictAndInRange) {
  auto args = Parse({"--seconds", "4294967306"});
  EXPECT_EQ(args->GetInt("seconds", 1, 10, 1000000).message(),
            "--seconds: expected an integer in [10, 1000000], got \"4294967306\"");
  args = Parse({"--seconds", "-5"});
  EXPECT_EQ(args->GetInt("seconds", 1, 0, 100).message(), "--seconds: expected an integer in [0, 100], got \"-5\"");
  args = Parse({"--seconds", "12abc"});
  EXPECT_EQ(args->GetInt("seconds", 1, 0, 100).message(), "--seconds: expected an integer, got \"12abc\"");
  args = Parse({"--seconds", "99999999999999999999"});
  EXPECT_FALSE(args->GetInt("seconds", 1).ok());
  args = Parse({"--seconds", "42"});
  EXPECT_EQ(*args->GetInt("seconds", 1, 0, 100), 42);
  args = Parse({});
  EXPECT_EQ(*args->GetInt("seconds", 1000, 0, 100), 1000);  // absent: the fallback, whatever the range
}

}  // namespace
}  // namespace sonomap

#include "common/log.h"

namespace sonomap {
namespace {

// A log line as people read it, or as one JSON object that a message
// quoting client input cannot break.
TEST(LogTest, TextOrOneJsonObjectPerLine) {
  const LogOptions text{"sonomap-server", false, LogLevel::kInfo};
  EXPECT_EQ(FormatLogLine(text, LogLevel::kWarn, "session_closed", "closing session 7: gone", 0),
            "sonomap-server: closing session 7: gone");
  const LogOptions json{"sonomap-server", true, LogLevel::kInfo};
  EXPECT_EQ(FormatLogLine(json, LogLevel::kError, "storage_error", "a \"quoted\"\nline", 1765780200123),
            "{\"ts\":\"2025-12-15T06:30:00.123Z\",\"level\":\"error\",\"program\":\"sonomap-server\","
            "\"event\":\"storage_error\",\"msg\":\"a \\\"quoted\\\"\\nline\"}");
  EXPECT_EQ(*ParseLogLevel("debug"), LogLevel::kDebug);
  EXPECT_EQ(ParseLogLevel("loud").message(), "--log-level: expected error, warn, info or debug, got \"loud\"");
}

}  // namespace
}  // namespace sonomap
