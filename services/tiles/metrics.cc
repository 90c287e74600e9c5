#include "services/tiles/metrics.h"

#include "absl/strings/str_cat.h"
#include "fmt/format.h"

namespace semedge::tiles {

void Metrics::RecordRequest(const std::string& transport,
                            const std::string& route,
                            const std::string& code,
                            double seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++requests_[{transport, route, code}];
  Histogram& histogram = latency_[{transport, route}];
  for (size_t i = 0; i < kBucketsS.size(); ++i) {
    if (seconds <= kBucketsS[i]) ++histogram.buckets[i];
  }
  ++histogram.count;
  histogram.sum_s += seconds;
}

std::string Metrics::Render(const TileCache::Stats& cache) const {
  std::string out;
  std::lock_guard<std::mutex> lock(mutex_);
  absl::StrAppend(&out,
                  "# HELP semedge_tiles_requests_total Requests answered, by transport, route and status.\n"
                  "# TYPE semedge_tiles_requests_total counter\n");
  for (const auto& [labels, count] : requests_) {
    const auto& [transport, route, code] = labels;
    absl::StrAppend(&out, "semedge_tiles_requests_total{transport=\"", transport, "\",route=\"", route,
                    "\",code=\"", code, "\"} ", count, "\n");
  }
  absl::StrAppend(&out,
                  "# HELP semedge_tiles_request_duration_seconds Request latency, by transport and route.\n"
                  "# TYPE semedge_tiles_request_duration_seconds histogram\n");
  for (const auto& [labels, histogram] : latency_) {
    const std::string prefix =
        absl::StrCat("semedge_tiles_request_duration_seconds_bucket{transport=\"", labels.first,
                     "\",route=\"", labels.second, "\",le=\"");
    for (size_t i = 0; i < kBucketsS.size(); ++i) {
      absl::StrAppend(&out, prefix, fmt::format("{}", kBucketsS[i]), "\"} ", histogram.buckets[i], "\n");
    }
    absl::StrAppend(&out, prefix, "+Inf\"} ", histogram.count, "\n");
    const std::string labels_text =
        absl::StrCat("{transport=\"", labels.first, "\",route=\"", labels.second, "\"} ");
    absl::StrAppend(&out, "semedge_tiles_request_duration_seconds_sum", labels_text,
                    fmt::format("{}", histogram.sum_s), "\n");
    absl::StrAppend(&out, "semedge_tiles_request_duration_seconds_count", labels_text, histogram.count, "\n");
  }
  auto counter = [&out](const char* name, const char* help, int64_t value) {
    absl::StrAppend(&out, "# HELP ", name, " ", help, "\n# TYPE ", name, " counter\n", name, " ", value, "\n");
  };
  auto gauge = [&out](const char* name, const char* help, int64_t value) {
    absl::StrAppend(&out, "# HELP ", name, " ", help, "\n# TYPE ", name, " gauge\n", name, " ", value, "\n");
  };
  counter("semedge_tiles_cache_hits_total", "Tile requests answered from the cache.", cache.hits);
  counter("semedge_tiles_cache_misses_total", "Tile requests that queried the database.", cache.misses);
  counter("semedge_tiles_cache_invalidated_total", "Cache entries dropped by publications.",
          cache.invalidated_entries);
  counter("semedge_tiles_cache_stale_refusals_total",
          "Tiles not cached because a publication arrived while they were computed.", cache.stale_refusals);
  counter("semedge_tiles_cache_evictions_total", "Cache entries evicted for space.", cache.evictions);
  counter("semedge_tiles_cache_clears_total", "Full cache drops (listener (re)connects).", cache.clears);
  gauge("semedge_tiles_cache_entries", "Tiles in the cache.", cache.entries);
  gauge("semedge_tiles_cache_bytes", "Bytes held by the cache.", cache.bytes);
  return out;
}

}  // namespace semedge::tiles
