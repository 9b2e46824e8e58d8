// ROS 1 messages decoded from their definition text (robot_agent/bag/ros_message.h),
// and what a hostile definition or message gets: an error naming the line
// or the field, never a read past the bytes.

#include "robot_agent/bag/ros_message.h"

#include <gtest/gtest.h>

#include <string>

namespace sonomap::bag {
namespace {

const std::string kSeparator(80, '=');
// A LaserScan-like type with every kind of field: a nested Header by its
// short name, a constant, comments, a fixed array, a variable array of
// messages, strings, time and duration.
const std::string kDefinition =
    "# a comment line\n"
    "Header header            # the short name of std_msgs/Header\n"
    "uint8 KIND_A=3           # a constant: not on the wire\n"
    "string NAME=with # inside\n"
    "float32[] ranges\n"
    "int16[2] pair\n"
    "Item[] items\n"
    "duration wait\n"
    "bool flag\n"
    "float64 value\n" +
    kSeparator + "\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n" +
    kSeparator + "\nMSG: test_msgs/Item\nstring label\nint64 count\n";

std::vector<uint8_t> Example() {
  RosWriter w;
  w.U32(7), w.Time(1700000000, 250), w.String("laser");
  w.U32(3), w.F32(1.5f), w.F32(2.5f), w.F32(-1.0f);
  w.U8(0xff), w.U8(0xff), w.U8(2), w.U8(0);  // int16 -1, 2
  w.U32(2);
  w.String("a"), w.U32(5), w.U32(0);
  w.String("bc"), w.U32(0xffffffff), w.U32(0xffffffff);  // int64 -1
  w.I32(-2), w.I32(500);
  w.U8(1);
  w.F64(0.125);
  return w.bytes();
}

TEST(RosMessageTest, DecodesEveryKindOfFieldFromItsDefinition) {
  auto schema = MessageSchema::Parse("test_msgs/Scan", kDefinition);
  ASSERT_TRUE(schema.ok()) << schema.message();
  auto v = schema->Decode(Example());
  ASSERT_TRUE(v.ok()) << v.message();
  EXPECT_EQ(v->Find("header.seq")->number, 7);
  EXPECT_EQ(v->Find("header.stamp")->Nanoseconds(), 1700000000LL * 1000000000 + 250);
  EXPECT_EQ(v->Find("header.frame_id")->text, "laser");
  EXPECT_EQ(v->Find("ranges")->Numbers(), (std::vector<double>{1.5, 2.5, -1.0}));
  EXPECT_EQ(v->Find("pair")->Numbers(), (std::vector<double>{-1, 2}));
  ASSERT_EQ(v->Find("items")->items.size(), 2u);
  EXPECT_EQ(v->Find("items")->items[1].Find("label")->text, "bc");
  EXPECT_EQ(v->Find("items")->items[1].Find("count")->number, -1);
  EXPECT_EQ(v->Find("wait")->sec, -2);
  EXPECT_EQ(v->Find("flag")->number, 1);
  EXPECT_EQ(v->Find("value")->number, 0.125);
  EXPECT_EQ(v->Find("KIND_A"), nullptr);
  EXPECT_EQ(v->Find("header.nothing"), nullptr);
}

TEST(RosMessageTest, EveryCutOfAMessageIsAnErrorNamingItsField) {
  auto schema = MessageSchema::Parse("test_msgs/Scan", kDefinition);
  ASSERT_TRUE(schema.ok()) << schema.message();
  const auto bytes = Example();
  for (size_t n = 0; n < bytes.size(); ++n) {
    auto v = schema->Decode(std::span(bytes.data(), n));
    ASSERT_FALSE(v.ok()) << n;
    EXPECT_EQ(v.message().rfind("test_msgs/Scan field ", 0), 0u) << v.message();
  }
  auto extra = bytes;
  extra.push_back(0);
  auto v = schema->Decode(extra);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.message(), "test_msgs/Scan: 1 bytes after the message's last field (another type than its definition?)");
}

TEST(RosMessageTest, ACountPastTheEndIsAnErrorNotAnAllocation) {
  auto schema = MessageSchema::Parse("t/Big", "float64[] values\nEmpty[] nothing\n" + kSeparator + "\nMSG: t/Empty\n");
  ASSERT_TRUE(schema.ok()) << schema.message();
  RosWriter w;
  w.U32(0xfffffff0);  // 4 billion doubles in 4 bytes
  auto v = schema->Decode(w.bytes());
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.message(), "t/Big field values: 4294967280 elements run past the message's end");
  RosWriter empties;
  empties.U32(0), empties.U32(0xffffffff);  // 4 billion empty messages: none on the wire, all in memory
  v = schema->Decode(empties.bytes());
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.message(), "t/Big field nothing: 4294967295 elements run past the message's end");
}

TEST(RosMessageTest, ADefinitionThatNamesItselfStopsAtADepth) {
  auto schema = MessageSchema::Parse("t/Loop", "Loop next\n" + kSeparator + "\nMSG: t/Loop\nLoop next\n");
  ASSERT_TRUE(schema.ok()) << schema.message();
  auto v = schema->Decode({});
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.message().find("nested more than 32 deep"), std::string::npos) << v.message();
}

TEST(RosMessageTest, ABadDefinitionNamesItsLine) {
  struct Case {
    std::string definition, expected;
  };
  for (const auto& c : std::vector<Case>{
           {"float32\n", "message definition of t/T: line 1 (\"float32\"): expected \"TYPE NAME\""},
           {"uint8 a\nPoint p\n", "message definition of t/T: line 2 (\"Point p\"): type t/Point has no \"MSG: t/Point\" section"},
           {"int8[x] a\n", "message definition of t/T: line 1 (\"int8[x] a\"): a fixed array's length is a number up to 1e8"},
           {"int8[0] a\n", "message definition of t/T: line 1 (\"int8[0] a\"): a fixed array's length is a number up to 1e8"},
           {"int8 a\n" + kSeparator + "\nt/U\n", "message definition of t/T: line 3: expected \"MSG: pkg/Name\" after a separator, got \"t/U\""},
       }) {
    auto schema = MessageSchema::Parse("t/T", c.definition);
    ASSERT_FALSE(schema.ok()) << c.definition;
    EXPECT_EQ(schema.message(), c.expected);
  }
}

}  // namespace
}  // namespace sonomap::bag
