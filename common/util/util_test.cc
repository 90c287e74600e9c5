#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "common/util/env.h"
#include "common/util/file.h"
#include "common/util/hex.h"
#include "common/util/sha256.h"

namespace semedge::util {
namespace {

TEST(Hex, RoundTrips) {
  const std::string bytes("\x00\x01\xab\xff", 4);
  EXPECT_EQ(ToHex(bytes), "0001abff");
  EXPECT_EQ(FromHex("0001ABff"), bytes);
  EXPECT_FALSE(FromHex("abc").has_value());
  EXPECT_FALSE(FromHex("zz").has_value());
}

TEST(Sha256, MatchesKnownDigests) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(HmacSha256, MatchesRfc4231Case2) {
  EXPECT_EQ(ToHex(HmacSha256("Jefe", "what do ya want for nothing?")),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
}

TEST(ConstantTimeEquals, ComparesContentAndLength) {
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
}

}  // namespace
TEST(AcceptDashedFlags, RewritesFlagNamesOnly) {
  std::vector<std::string> words = {"prog", "--km-per-session", "2", "--gps-sigma=1.5", "replay", "my-dir",
                                    "--out=/tmp/a-b", "-v", "--", "--keep-this"};
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  AcceptDashedFlags(static_cast<int>(argv.size()), argv.data());
  EXPECT_STREQ(argv[1], "--km_per_session");
  EXPECT_STREQ(argv[2], "2");
  EXPECT_STREQ(argv[3], "--gps_sigma=1.5");
  EXPECT_STREQ(argv[5], "my-dir");
  EXPECT_STREQ(argv[6], "--out=/tmp/a-b");
  EXPECT_STREQ(argv[7], "-v");
  EXPECT_STREQ(argv[9], "--keep-this");
}

TEST(ReadFileToString, ReadsEveryByteAndNamesAMissingFile) {
  const std::string path = ::testing::TempDir() + "/semedge-file-test.bin";
  const std::string bytes("a\0b\xff\n", 5);
  { std::ofstream(path, std::ios::binary) << bytes; }
  EXPECT_EQ(ReadFileToString(path).value(), bytes);
  const absl::StatusOr<std::string> missing = ReadFileToString("/nonexistent/x");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/x"), absl::string_view::npos);
}

}  // namespace semedge::util
