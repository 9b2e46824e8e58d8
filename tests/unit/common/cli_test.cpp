#include "common/cli.h"

#include <gtest/gtest.h>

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
