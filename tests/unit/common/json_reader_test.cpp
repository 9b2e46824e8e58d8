#include "common/json_reader.h"
#include "common/json_text.h"

#include <gtest/gtest.h>

namespace sonomap {
namespace {

TEST(ParseJsonTest, RefusesAKeyGivenTwiceNamingItsPath) {
  EXPECT_EQ(ParseJson(R"({"a": 1, "a": 2})").message(), "not valid JSON: the key a is given twice");
  EXPECT_EQ(ParseJson(R"({"robot": {"array": {"fs": 1, "mics": 4, "fs": 2}}})").message(),
            "not valid JSON: the key robot.array.fs is given twice");
  // Inside arrays the path carries the element's index, past nested values.
  EXPECT_EQ(ParseJson(R"({"lasers": [{"name": "f", "x": [1, {"y": 2}]}, {"name": "b", "name": "c"}]})").message(),
            "not valid JSON: the key lasers[1].name is given twice");
  EXPECT_EQ(ParseJson(R"([[1, 2], [{"k": 1}], {"k": 0, "k": 0}])").message(),
            "not valid JSON: the key [2].k is given twice");
}

TEST(ParseJsonTest, TheSameKeyInDifferentObjectsIsFine) {
  auto v = ParseJson(R"({"a": {"k": 1}, "b": {"k": 2}, "c": [{"k": 3}, {"k": 4}], "k": 5})");
  ASSERT_TRUE(v.ok()) << v.message();
  EXPECT_EQ(v->at("c").at(1).at("k").as_int64(), 4);
}

TEST(ParseJsonTest, SyntaxErrorsAndCommentsAreRefused) {
  EXPECT_FALSE(ParseJson(R"({"a": 1,})").ok());
  EXPECT_FALSE(ParseJson("{\"a\": 1 /* c */}").ok());
  EXPECT_FALSE(ParseJson("").ok());
}

}  // namespace
}  // namespace sonomap

namespace sonomap {
namespace {

TEST(JsonTextTest, WritesNumbersInTheirShortestDecimalForm) {
  const boost::json::value v = boost::json::parse(R"({"a": [0.99, 8.898, 1e-7, 3e21, 12, -4, true, null], "s": "q\"uote"})");
  // Boost.JSON 1.81 would write 9.9E-1 and 8.898E0.
  EXPECT_EQ(JsonText(v), R"({"a":[0.99,8.898,1e-07,3e+21,12,-4,true,null],"s":"q\"uote"})");
  EXPECT_EQ(boost::json::parse(JsonText(v)), v);  // the same numbers read back
}

}  // namespace
}  // namespace sonomap
