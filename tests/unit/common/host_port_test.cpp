// HOST:PORT as --listen, --shard-peers and the agent's --server take it.

#include "common/host_port.h"

#include <gtest/gtest.h>

namespace sonomap {
namespace {

TEST(HostPortTest, NamesAddressesAndBracketedIpv6) {
  for (const auto& [text, host, port] : std::vector<std::tuple<std::string, std::string, int>>{
           {"localhost:8080", "localhost", 8080},
           {"sonomap-s2:8080", "sonomap-s2", 8080},
           {"10.0.0.3:1", "10.0.0.3", 1},
           {"[::1]:65535", "::1", 65535},
           {"[fe80::1%eth0]:9000", "fe80::1%eth0", 9000}}) {
    const auto parsed = ParseHostPort(text);
    ASSERT_TRUE(parsed.ok()) << text << ": " << parsed.message();
    EXPECT_EQ(parsed->host, host) << text;
    EXPECT_EQ(parsed->port, port) << text;
    EXPECT_EQ(parsed->text(), text) << "back to text";
  }
  EXPECT_EQ(ParseHostPort("0.0.0.0:0", 0)->port, 0);  // a listening address may ask for any port
}

TEST(HostPortTest, WhatIsNotHostPortIsNamed) {
  for (const std::string text : {"", "h", ":80", "h:", "h:0", "h:65536", "h:80x", "h:-1", "::1:8080", "[::1]8080",
                                 "[]:80", "[::1:80", "h/x:80", "h :80", "http://h:80"}) {
    const auto parsed = ParseHostPort(text);
    ASSERT_FALSE(parsed.ok()) << text;
    EXPECT_EQ(parsed.message(), "expected HOST:PORT with a port in [1, 65535], got \"" + text + "\"");
  }
  EXPECT_NE(ParseHostPort("h:x", 0).message().find("[0, 65535]"), std::string::npos);
}

}  // namespace
}  // namespace sonomap
