#include "common/sha256.h"

#include <gtest/gtest.h>

#include <string>

namespace sonomap {
namespace {

TEST(Sha256Test, KnownDigestsAndAnyPartsGiveTheSame) {
  // FIPS 180-4's examples.
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  std::string data;
  for (int i = 0; i < 1000; ++i) data += static_cast<char>(i * 7 + 3);
  const std::string whole = Sha256Hex(data);
  // Parts that cross the 64-byte blocks anywhere, and empty parts.
  for (const size_t part : {size_t{1}, size_t{7}, size_t{55}, size_t{63}, size_t{64}, size_t{65}, size_t{500}}) {
    Sha256 sha;
    for (size_t at = 0; at < data.size(); at += part) {
      sha.Update(std::string_view(data).substr(at, part));
      sha.Update("");
    }
    EXPECT_EQ(sha.FinalHex(), whole) << "parts of " << part;
  }
}

}  // namespace
}  // namespace sonomap
