#include "services/merge/descriptor_matcher.h"

#include <algorithm>
#include <random>

#include <gtest/gtest.h>

namespace semedge::merge {
namespace {

submap::Descriptor RandomDescriptor(std::mt19937* random) {
  submap::Descriptor descriptor;
  for (uint8_t& byte : descriptor) byte = static_cast<uint8_t>((*random)() & 0xff);
  return descriptor;
}

submap::Descriptor Flipped(submap::Descriptor descriptor, int bits) {
  for (int bit = 0; bit < bits; ++bit)
    descriptor[(bit * 7) % 32] ^= static_cast<uint8_t>(1 << (bit % 8));
  return descriptor;
}

TEST(HammingDistance, CountsDifferingBits) {
  std::mt19937 random(1);
  const submap::Descriptor a = RandomDescriptor(&random);
  EXPECT_EQ(HammingDistance(a, a), 0);
  EXPECT_EQ(HammingDistance(a, Flipped(a, 5)), 5);
  submap::Descriptor b = a;
  for (uint8_t& byte : b) byte = static_cast<uint8_t>(~byte);
  EXPECT_EQ(HammingDistance(a, b), 256);
}

// Descriptors of a submap that sends 128 bits end in zeros: compared on the first 128 bits,
// a full descriptor's other bits do not count.
TEST(HammingDistance, ComparesTheFirstBits) {
  std::mt19937 random(5);
  const submap::Descriptor a = RandomDescriptor(&random);
  submap::Descriptor cut = Flipped(a, 3);  // bytes 0, 7, 14
  std::fill(cut.begin() + 16, cut.end(), uint8_t{0});
  EXPECT_EQ(HammingDistance(a, cut, 128), 3);
  EXPECT_EQ(HammingDistance(a, cut, 64), 2);
  EXPECT_GT(HammingDistance(a, cut), 3 + 40);  // a's other 128 bits against zeros
}

TEST(DescriptorMatcher, MatchesOnTheFirstBitsWithTheLimitInProportion) {
  std::mt19937 random(6);
  std::vector<submap::Descriptor> reference(50);
  for (submap::Descriptor& d : reference) d = RandomDescriptor(&random);
  // 20 and 40 bits flipped in the first 128 (Flipped spreads bit k over bytes 7k mod 32;
  // pick flips in the first half only), the rest cleared as a 128-bit submap sends it.
  auto cut_copy = [&](const submap::Descriptor& d, int flips) {
    submap::Descriptor copy = d;
    for (int k = 0; k < flips; ++k) copy[k % 16] ^= static_cast<uint8_t>(1 << ((k / 16) % 8));
    std::fill(copy.begin() + 16, copy.end(), uint8_t{0});
    return copy;
  };
  const std::vector<submap::Descriptor> query = {cut_copy(reference[3], 20), cut_copy(reference[9], 40)};
  std::vector<const submap::Descriptor*> query_pointers;
  std::vector<const submap::Descriptor*> reference_pointers;
  for (const submap::Descriptor& d : query) query_pointers.push_back(&d);
  for (const submap::Descriptor& d : reference) reference_pointers.push_back(&d);
  const DescriptorMatcher::Options options;  // 64 of 256 bits: 32 of 128
  EXPECT_EQ(options.MaxDistanceBits(128), 32);
  const std::vector<DescriptorMatch> matches = DescriptorMatcher::Match(query_pointers, reference_pointers, options, 128);
  ASSERT_EQ(matches.size(), 1u);  // 40 of 128 bits is beyond the limit
  EXPECT_EQ(matches[0].query_index, 0);
  EXPECT_EQ(matches[0].reference_index, 3);
  EXPECT_EQ(matches[0].distance_bits, 20);
  // On all 256 bits the cleared half puts every pair far apart.
  EXPECT_TRUE(DescriptorMatcher::Match(query_pointers, reference_pointers, options).empty());
}

TEST(DescriptorMatcher, MatchesNoisyCopies) {
  std::mt19937 random(2);
  std::vector<submap::Descriptor> reference(50);
  for (submap::Descriptor& d : reference) d = RandomDescriptor(&random);
  std::vector<submap::Descriptor> query = {
      Flipped(reference[7], 10), Flipped(reference[30], 20), RandomDescriptor(&random)};
  std::vector<const submap::Descriptor*> query_pointers;
  std::vector<const submap::Descriptor*> reference_pointers;
  for (const submap::Descriptor& d : query) query_pointers.push_back(&d);
  for (const submap::Descriptor& d : reference) reference_pointers.push_back(&d);
  const std::vector<DescriptorMatch> matches =
      DescriptorMatcher::Match(query_pointers, reference_pointers, DescriptorMatcher::Options());
  ASSERT_EQ(matches.size(), 2u);  // the unrelated one is too far from all
  EXPECT_EQ(matches[0].query_index, 0);
  EXPECT_EQ(matches[0].reference_index, 7);
  EXPECT_EQ(matches[0].distance_bits, 10);
  EXPECT_EQ(matches[1].query_index, 1);
  EXPECT_EQ(matches[1].reference_index, 30);
}

// Match counts bits with the processor's POPCNT where it has one, HammingDistance portably:
// the two agree on every pair.
TEST(DescriptorMatcher, DistancesAgreeWithHammingDistance) {
  std::mt19937 random(4);
  std::vector<submap::Descriptor> reference(40);
  for (submap::Descriptor& d : reference) d = RandomDescriptor(&random);
  std::vector<submap::Descriptor> query(30);
  for (size_t q = 0; q < query.size(); ++q) query[q] = Flipped(reference[q], static_cast<int>(q) * 8);
  std::vector<const submap::Descriptor*> query_pointers;
  std::vector<const submap::Descriptor*> reference_pointers;
  for (const submap::Descriptor& d : query) query_pointers.push_back(&d);
  for (const submap::Descriptor& d : reference) reference_pointers.push_back(&d);
  DescriptorMatcher::Options everything;
  everything.max_distance_bits = 256;
  everything.max_ratio = 1.0;
  everything.mutual_check = false;
  const std::vector<DescriptorMatch> matches = DescriptorMatcher::Match(query_pointers, reference_pointers, everything);
  ASSERT_GE(matches.size(), 10u);
  for (const DescriptorMatch& m : matches) {
    EXPECT_EQ(m.distance_bits, HammingDistance(query[m.query_index], reference[m.reference_index])) << m.query_index;
  }
}

TEST(DescriptorMatcher, RatioTestDropsAmbiguousMatches) {
  std::mt19937 random(3);
  const submap::Descriptor base = RandomDescriptor(&random);
  // Two references almost equally close to the query.
  const std::vector<submap::Descriptor> reference = {Flipped(base, 10), Flipped(base, 11)};
  const submap::Descriptor query = base;
  const std::vector<const submap::Descriptor*> query_pointers = {&query};
  const std::vector<const submap::Descriptor*> reference_pointers = {&reference[0], &reference[1]};
  DescriptorMatcher::Options options;
  EXPECT_TRUE(DescriptorMatcher::Match(query_pointers, reference_pointers, options).empty());
  options.max_ratio = 1.0;
  EXPECT_EQ(DescriptorMatcher::Match(query_pointers, reference_pointers, options).size(), 1u);
}

TEST(DescriptorMatcher, MutualCheckDropsOneSidedMatches) {
  std::mt19937 random(4);
  const submap::Descriptor base = RandomDescriptor(&random);
  // Both queries are nearest to the one reference; only the nearer of them is its nearest.
  const std::vector<submap::Descriptor> query = {Flipped(base, 4), Flipped(base, 30)};
  const submap::Descriptor reference = base;
  const std::vector<const submap::Descriptor*> query_pointers = {&query[0], &query[1]};
  const std::vector<const submap::Descriptor*> reference_pointers = {&reference};
  DescriptorMatcher::Options options;
  const std::vector<DescriptorMatch> matches =
      DescriptorMatcher::Match(query_pointers, reference_pointers, options);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].query_index, 0);
  options.mutual_check = false;
  EXPECT_EQ(DescriptorMatcher::Match(query_pointers, reference_pointers, options).size(), 2u);
}

TEST(DescriptorMatcher, ValidatesOptions) {
  DescriptorMatcher::Options options;
  EXPECT_TRUE(options.Validate().ok());
  options.max_distance_bits = 300;
  EXPECT_FALSE(options.Validate().ok());
  options = DescriptorMatcher::Options();
  options.max_ratio = 0.0;
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace semedge::merge
