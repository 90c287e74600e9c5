#include "common/submap/range_coder.h"

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace semedge::submap {
namespace {

TEST(RangeCoder, BitsAndDirectBitsComeBack) {
  std::mt19937 rng(7);
  // Bits of very different probabilities, so that carries and runs of 0xFF bytes (which wait
  // for a carry) come up.
  std::vector<int> bits;
  std::vector<int> kinds;
  std::vector<uint32_t> direct;
  for (int i = 0; i < 200000; ++i) {
    const int kind = static_cast<int>(rng() % 4);
    kinds.push_back(kind);
    const double p_one = kind == 0 ? 0.001 : kind == 1 ? 0.5 : kind == 2 ? 0.97 : 0.2;
    bits.push_back(std::uniform_real_distribution<double>(0, 1)(rng) < p_one ? 1 : 0);
    direct.push_back(static_cast<uint32_t>(rng()));
  }
  RangeEncoder encoder;
  std::vector<BitModel> models(4);
  for (size_t i = 0; i < bits.size(); ++i) {
    encoder.EncodeBit(bits[i], &models[kinds[i]]);
    if (i % 97 == 0) encoder.EncodeDirect(direct[i], static_cast<int>(i % 33));
  }
  const std::string bytes = encoder.Finish();
  EXPECT_NE(bytes.find('\xff'), std::string::npos);

  RangeDecoder decoder(bytes);
  std::vector<BitModel> decoder_models(4);
  for (size_t i = 0; i < bits.size(); ++i) {
    ASSERT_EQ(decoder.DecodeBit(&decoder_models[kinds[i]]), bits[i]) << "bit " << i;
    if (i % 97 == 0) {
      const int count = static_cast<int>(i % 33);
      const uint32_t mask = count == 32 ? 0xFFFFFFFFu : (1u << count) - 1;
      ASSERT_EQ(decoder.DecodeDirect(count), direct[i] & mask) << "direct bits at " << i;
    }
  }
  EXPECT_TRUE(decoder.Done());
}

TEST(RangeCoder, CostsCloseToTheEntropy) {
  std::mt19937 rng(3);
  const double p_one = 0.05;
  const int n = 100000;
  RangeEncoder encoder;
  BitModel model;
  for (int i = 0; i < n; ++i) {
    encoder.EncodeBit(std::uniform_real_distribution<double>(0, 1)(rng) < p_one ? 1 : 0, &model);
  }
  const double entropy_bits = n * -(p_one * std::log2(p_one) + (1 - p_one) * std::log2(1 - p_one));
  const double coded_bits = 8.0 * encoder.Finish().size();
  // An adaptive model pays a little for following the probability; a static one would not.
  EXPECT_GT(coded_bits, entropy_bits);
  EXPECT_LT(coded_bits, 1.1 * entropy_bits);
}

TEST(RangeCoder, TruncatedAndOverlongStreamsAreNotDone) {
  RangeEncoder encoder;
  BitModel model;
  for (int i = 0; i < 1000; ++i) encoder.EncodeBit(i % 3 == 0, &model);
  const std::string bytes = encoder.Finish();
  {
    RangeDecoder decoder(std::string_view(bytes).substr(0, bytes.size() - 3));
    BitModel m;
    for (int i = 0; i < 1000; ++i) decoder.DecodeBit(&m);
    EXPECT_TRUE(decoder.truncated());
    EXPECT_FALSE(decoder.Done());
  }
  {
    const std::string longer = bytes + "x";
    RangeDecoder decoder(longer);
    BitModel m;
    for (int i = 0; i < 1000; ++i) EXPECT_EQ(decoder.DecodeBit(&m), i % 3 == 0 ? 1 : 0);
    EXPECT_FALSE(decoder.truncated());
    EXPECT_FALSE(decoder.Done());
  }
  {
    RangeDecoder decoder("");
    BitModel m;
    decoder.DecodeBit(&m);
    EXPECT_TRUE(decoder.truncated());
  }
  {
    // No encoder starts with anything but its zero cache byte.
    std::string other = bytes;
    other[0] = '\x01';
    RangeDecoder decoder(other);
    BitModel m;
    for (int i = 0; i < 1000; ++i) decoder.DecodeBit(&m);
    EXPECT_TRUE(decoder.corrupt());
    EXPECT_FALSE(decoder.Done());
  }
}

TEST(IntegerModel, ValuesComeBackAcrossTheRange) {
  const int64_t max = (int64_t{1} << 32) - 1;
  std::vector<int64_t> values = {0, 1, -1, 2, -2, 3, 4, 7, 8, -255, 256, 65535, -65536, max, -max, max - 1};
  std::mt19937_64 rng(11);
  for (int i = 0; i < 20000; ++i) {
    const int bits = static_cast<int>(rng() % 33);
    const int64_t magnitude = bits == 0 ? 0 : static_cast<int64_t>(rng() >> (64 - bits));
    values.push_back(rng() % 2 ? magnitude : -magnitude);
  }
  RangeEncoder encoder;
  IntegerModel model;
  for (int64_t v : values) model.Encode(v, &encoder);
  const std::string bytes = encoder.Finish();
  RangeDecoder decoder(bytes);
  IntegerModel decoder_model;
  for (size_t i = 0; i < values.size(); ++i) ASSERT_EQ(decoder_model.Decode(&decoder), values[i]) << "value " << i;
  EXPECT_TRUE(decoder.Done());
}

TEST(IntegerModel, RecurringSmallValuesCostABitOrTwo) {
  std::mt19937 rng(5);
  RangeEncoder encoder;
  IntegerModel model;
  const int n = 10000;
  for (int i = 0; i < n; ++i) model.Encode(std::uniform_int_distribution<int>(-1, 1)(rng), &encoder);
  // A uniform choice of three values carries log2(3) = 1.58 bits.
  const double bits_per_value = 8.0 * encoder.Finish().size() / n;
  EXPECT_GT(bits_per_value, 1.58);
  EXPECT_LT(bits_per_value, 1.8);
}

}  // namespace
}  // namespace semedge::submap
