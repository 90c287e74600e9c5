#include "services/tiles/tile_cache.h"

#include <gtest/gtest.h>

#include "services/tiles/gzip.h"

namespace semedge::tiles {
namespace {

std::shared_ptr<const TileContent> Content(const std::string& mvt) {
  auto content = std::make_shared<TileContent>();
  content->mvt = mvt;
  content->etag = mvt;
  return content;
}

TileCache::Key MvtKey(int z, int64_t x, int64_t y) { return TileCache::Key{{z, x, y}, TileFormat::kMvt}; }

// Processing tile 16/100/200 and tiles of other zooms around it.
TEST(ServedTileOverlaps, FollowsTheTileTree) {
  const geo::TileKey processing{16, 100, 200};
  EXPECT_TRUE(ServedTileOverlaps({16, 100, 200}, processing, 0.0, 0.0));
  EXPECT_FALSE(ServedTileOverlaps({16, 101, 200}, processing, 0.0, 0.0));  // touches only
  EXPECT_TRUE(ServedTileOverlaps({16, 101, 200}, processing, 1.0 / 64, 0.0));  // its buffer reaches in
  EXPECT_TRUE(ServedTileOverlaps({14, 25, 50}, processing, 0.0, 0.0));  // ancestor
  EXPECT_FALSE(ServedTileOverlaps({14, 26, 50}, processing, 0.0, 0.0));
  EXPECT_TRUE(ServedTileOverlaps({18, 403, 803}, processing, 0.0, 0.0));  // descendant
  EXPECT_FALSE(ServedTileOverlaps({18, 404, 803}, processing, 0.0, 0.0));
  EXPECT_TRUE(ServedTileOverlaps({0, 0, 0}, processing, 0.0, 0.0));
}

// Edges reach up to the overhang beyond their processing tile (small outlines across a seam):
// served tiles that near it count as overlapping, farther ones do not.
TEST(ServedTileOverlaps, ReachesAsFarAsTheProcessingTilesOverhang) {
  // Vaduz: a z16 tile is 417 m wide, a z22 tile 6.5 m.
  const geo::TileKey processing = geo::TileContaining(9.52, 47.14, 16);
  const int64_t right = (processing.x + 1) * 64;  // the first z22 column east of it
  const int64_t row = processing.y * 64 + 10;
  EXPECT_FALSE(ServedTileOverlaps({22, right, row}, processing, 0.0, 0.0));
  EXPECT_TRUE(ServedTileOverlaps({22, right, row}, processing, 0.0, 5.0));      // within 5 m of the seam
  EXPECT_FALSE(ServedTileOverlaps({22, right + 1, row}, processing, 0.0, 5.0));  // 6.5 m and more beyond
  EXPECT_TRUE(ServedTileOverlaps({22, right + 1, row}, processing, 0.0, 8.0));
  EXPECT_FALSE(ServedTileOverlaps({16, processing.x + 1, processing.y}, processing, 0.0, 0.0));
  EXPECT_TRUE(ServedTileOverlaps({16, processing.x + 1, processing.y}, processing, 0.0, 5.0));
}

TEST(TileCache, InvalidatesServedTilesWithinTheOverhangOfARepublishedTile) {
  const geo::TileKey processing = geo::TileContaining(9.52, 47.14, 16);
  const geo::TileKey near{22, (processing.x + 1) * 64, processing.y * 64 + 10};
  const geo::TileKey far{22, (processing.x + 1) * 64 + 2, processing.y * 64 + 10};
  TileCache cache(TileCache::Options{});
  cache.SetEnabled(true);
  ASSERT_TRUE(cache.Insert(MvtKey(near.z, near.x, near.y), Content("near"), cache.Ticket()));
  ASSERT_TRUE(cache.Insert(MvtKey(far.z, far.x, far.y), Content("far"), cache.Ticket()));
  cache.InvalidateProcessingTile(processing);
  EXPECT_EQ(cache.Find(MvtKey(near.z, near.x, near.y)), nullptr);
  EXPECT_NE(cache.Find(MvtKey(far.z, far.x, far.y)), nullptr);

  TileCache::Options bad;
  bad.processing_overhang_m = -1.0;
  EXPECT_NE(bad.Validate().message().find("processing_overhang_m"), std::string::npos);
}

TEST(TileCache, FindsWhatWasInsertedOnlyWhileEnabled) {
  TileCache cache(TileCache::Options{});
  EXPECT_FALSE(cache.Insert(MvtKey(16, 1, 1), Content("a"), cache.Ticket()));
  cache.SetEnabled(true);
  EXPECT_TRUE(cache.Insert(MvtKey(16, 1, 1), Content("a"), cache.Ticket()));
  ASSERT_NE(cache.Find(MvtKey(16, 1, 1)), nullptr);
  EXPECT_EQ(cache.Find(MvtKey(16, 1, 1))->mvt, "a");
  EXPECT_EQ(cache.Find(TileCache::Key{{16, 1, 1}, TileFormat::kEdges}), nullptr);
  EXPECT_EQ(cache.stats().hits, 2);
  EXPECT_EQ(cache.stats().misses, 1);
  cache.SetEnabled(false);
  EXPECT_EQ(cache.Find(MvtKey(16, 1, 1)), nullptr);
}

TEST(TileCache, InvalidationDropsOverlappingTilesOnly) {
  TileCache cache(TileCache::Options{});
  cache.SetEnabled(true);
  cache.Insert(MvtKey(16, 100, 200), Content("a"), cache.Ticket());
  cache.Insert(MvtKey(14, 25, 50), Content("b"), cache.Ticket());
  cache.Insert(MvtKey(16, 300, 200), Content("c"), cache.Ticket());
  cache.InvalidateProcessingTile({16, 100, 200});
  EXPECT_EQ(cache.Find(MvtKey(16, 100, 200)), nullptr);
  EXPECT_EQ(cache.Find(MvtKey(14, 25, 50)), nullptr);
  EXPECT_NE(cache.Find(MvtKey(16, 300, 200)), nullptr);
  EXPECT_EQ(cache.stats().invalidated_entries, 2);
}

// A tile read before a publication was processed must not be stored after it.
TEST(TileCache, RefusesContentReadBeforeAnOverlappingPublication) {
  TileCache cache(TileCache::Options{});
  cache.SetEnabled(true);
  const uint64_t ticket = cache.Ticket();
  cache.InvalidateProcessingTile({16, 100, 200});
  EXPECT_FALSE(cache.Insert(MvtKey(17, 200, 400), Content("old"), ticket));
  // Elsewhere, the same ticket is still good.
  EXPECT_TRUE(cache.Insert(MvtKey(17, 900, 400), Content("x"), ticket));
  EXPECT_TRUE(cache.Insert(MvtKey(17, 200, 400), Content("new"), cache.Ticket()));
  EXPECT_EQ(cache.stats().stale_refusals, 1);
}

TEST(TileCache, ClearRefusesEveryEarlierTicket) {
  TileCache cache(TileCache::Options{});
  cache.SetEnabled(true);
  const uint64_t ticket = cache.Ticket();
  cache.Clear();
  EXPECT_FALSE(cache.Insert(MvtKey(16, 1, 1), Content("a"), ticket));
  EXPECT_TRUE(cache.Insert(MvtKey(16, 1, 1), Content("a"), cache.Ticket()));
}

TEST(TileCache, ForgottenInvalidationsRefuseOldTickets) {
  TileCache::Options options;
  options.invalidation_log_size = 2;
  TileCache cache(options);
  cache.SetEnabled(true);
  const uint64_t ticket = cache.Ticket();
  for (int i = 0; i < 3; ++i) cache.InvalidateProcessingTile({16, 5000 + i, 5000});
  EXPECT_FALSE(cache.Insert(MvtKey(16, 1, 1), Content("a"), ticket));
}

TEST(TileCache, EvictsLeastRecentlyUsed) {
  TileCache::Options options;
  options.capacity_bytes = 3 * static_cast<int64_t>(Content(std::string(1000, 'x'))->ByteSize());
  TileCache cache(options);
  cache.SetEnabled(true);
  for (int i = 0; i < 3; ++i) cache.Insert(MvtKey(16, i, 0), Content(std::string(1000, 'x')), cache.Ticket());
  cache.Find(MvtKey(16, 0, 0));
  cache.Insert(MvtKey(16, 3, 0), Content(std::string(1000, 'x')), cache.Ticket());
  EXPECT_NE(cache.Find(MvtKey(16, 0, 0)), nullptr);
  EXPECT_EQ(cache.Find(MvtKey(16, 1, 0)), nullptr);
  EXPECT_EQ(cache.stats().evictions, 1);
  EXPECT_EQ(cache.stats().entries, 3);
}

TEST(Gzip, RoundTripsAndReadsAcceptEncoding) {
  const std::string data(10000, 'q');
  const std::string packed = GzipCompress(data);
  EXPECT_LT(packed.size(), data.size() / 10);
  EXPECT_EQ(*GzipDecompress(packed), data);
  EXPECT_FALSE(GzipDecompress("nonsense").ok());
  EXPECT_TRUE(AcceptsGzip("gzip, deflate, br"));
  EXPECT_TRUE(AcceptsGzip("br;q=1.0, GZIP;q=0.5"));
  EXPECT_TRUE(AcceptsGzip("*"));
  EXPECT_FALSE(AcceptsGzip("gzip;q=0"));
  EXPECT_FALSE(AcceptsGzip("identity"));
  EXPECT_FALSE(AcceptsGzip(""));
}

}  // namespace
}  // namespace semedge::tiles
