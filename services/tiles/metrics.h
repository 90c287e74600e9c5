#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <tuple>

#include "services/tiles/tile_cache.h"

namespace semedge::tiles {

// Request counters and latency histograms of both transports, rendered in the Prometheus
// text format (version 0.0.4) together with the cache's figures.
//
//   metrics.RecordRequest("http", "tile", "200", 0.004);
//   std::string text = metrics.Render(cache.stats());
class Metrics {
 public:
  // Upper bounds of the latency buckets, seconds.
  static constexpr std::array<double, 12> kBucketsS = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5};

  // `transport`: "http" or "grpc"; `route`: "tile", "edges", ...; `code`: HTTP status or
  // gRPC code name.
  void RecordRequest(const std::string& transport,
                     const std::string& route,
                     const std::string& code,
                     double seconds);

  std::string Render(const TileCache::Stats& cache) const;

 private:
  struct Histogram {
    std::array<int64_t, kBucketsS.size()> buckets{};
    int64_t count = 0;
    double sum_s = 0.0;
  };
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, std::string>, int64_t> requests_;
  std::map<std::pair<std::string, std::string>, Histogram> latency_;
};

}  // namespace semedge::tiles
