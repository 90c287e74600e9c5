#include "services/tiles/tile_cache.h"

#include <algorithm>
#include <cmath>

namespace semedge::tiles {

size_t TileContent::ByteSize() const {
  size_t bytes = sizeof(TileContent) + mvt.size() + mvt_gzip.size() + etag.size();
  for (const Edge& edge : edges) {
    bytes += sizeof(Edge) + edge.semantic_class.size() + edge.type.size() +
             edge.points.size() * sizeof(Point3);
  }
  return bytes;
}

bool ServedTileOverlaps(const geo::TileKey& served,
                        const geo::TileKey& processing,
                        double margin,
                        double processing_overhang_m) {
  // The overhang in processing tiles, at the tile's edge farther from the equator (where a
  // tile is smallest on the ground, so that the fraction is an upper bound over the tile).
  const geo::LonLatBox bounds = geo::TileBounds(processing);
  const double far_latitude_deg = std::max(std::abs(bounds.min_latitude_deg), std::abs(bounds.max_latitude_deg));
  const double overhang = processing_overhang_m / geo::TileSizeMeters(processing.z, far_latitude_deg);
  // Both boxes in tile units of the served zoom (exact: powers of two).
  const double scale = std::ldexp(1.0, served.z - processing.z);
  const double p_x0 = (static_cast<double>(processing.x) - overhang) * scale;
  const double p_x1 = (static_cast<double>(processing.x + 1) + overhang) * scale;
  const double p_y0 = (static_cast<double>(processing.y) - overhang) * scale;
  const double p_y1 = (static_cast<double>(processing.y + 1) + overhang) * scale;
  const double s_x0 = static_cast<double>(served.x) - margin;
  const double s_x1 = static_cast<double>(served.x + 1) + margin;
  const double s_y0 = static_cast<double>(served.y) - margin;
  const double s_y1 = static_cast<double>(served.y + 1) + margin;
  return s_x0 < p_x1 && p_x0 < s_x1 && s_y0 < p_y1 && p_y0 < s_y1;
}

absl::Status TileCache::Options::Validate() const {
  if (capacity_bytes < 0) return absl::InvalidArgumentError("cache.capacity_bytes: must be >= 0");
  if (invalidation_log_size < 1) {
    return absl::InvalidArgumentError("cache.invalidation_log_size: must be >= 1");
  }
  if (!(margin >= 0.0 && margin < 1.0)) {
    return absl::InvalidArgumentError("cache.margin: must be in [0, 1)");
  }
  if (!(processing_overhang_m >= 0.0 && processing_overhang_m < 1000.0)) {
    return absl::InvalidArgumentError("cache.processing_overhang_m: must be in [0, 1000)");
  }
  return absl::OkStatus();
}

TileCache::TileCache(Options options) : options_(options) {}

std::shared_ptr<const TileContent> TileCache::Find(const Key& key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = enabled_ ? entries_.find(key) : entries_.end();
  if (it == entries_.end()) {
    ++stats_.misses;
    return nullptr;
  }
  ++stats_.hits;
  lru_.splice(lru_.begin(), lru_, it->second.lru);
  return it->second.content;
}

uint64_t TileCache::Ticket() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return generation_;
}

bool TileCache::Insert(const Key& key, std::shared_ptr<const TileContent> content, uint64_t ticket) {
  const size_t bytes = content->ByteSize();
  std::lock_guard<std::mutex> lock(mutex_);
  if (!enabled_ || options_.capacity_bytes == 0 || bytes > static_cast<size_t>(options_.capacity_bytes)) {
    return false;
  }
  bool stale = ticket < floor_;
  // The log is ordered by generation: only its tail can be newer than the ticket.
  for (auto it = log_.rbegin(); !stale && it != log_.rend() && it->first > ticket; ++it) {
    stale = ServedTileOverlaps(key.tile, it->second, options_.margin, options_.processing_overhang_m);
  }
  if (stale) {
    ++stats_.stale_refusals;
    return false;
  }
  if (auto existing = entries_.find(key); existing != entries_.end()) EraseLocked(existing);
  while (!lru_.empty() && stats_.bytes + static_cast<int64_t>(bytes) > options_.capacity_bytes) {
    EraseLocked(entries_.find(lru_.back()));
    ++stats_.evictions;
  }
  lru_.push_front(key);
  entries_[key] = Entry{std::move(content), bytes, lru_.begin()};
  stats_.bytes += static_cast<int64_t>(bytes);
  ++stats_.insertions;
  return true;
}

void TileCache::InvalidateProcessingTile(const geo::TileKey& processing) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++generation_;
  log_.emplace_back(generation_, processing);
  while (log_.size() > options_.invalidation_log_size) {
    floor_ = std::max(floor_, log_.front().first);
    log_.pop_front();
  }
  for (auto it = entries_.begin(); it != entries_.end();) {
    auto next = std::next(it);
    if (ServedTileOverlaps(it->first.tile, processing, options_.margin, options_.processing_overhang_m)) {
      EraseLocked(it);
      ++stats_.invalidated_entries;
    }
    it = next;
  }
}

void TileCache::Clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  ++generation_;
  floor_ = generation_;
  log_.clear();
  entries_.clear();
  lru_.clear();
  stats_.bytes = 0;
  ++stats_.clears;
}

void TileCache::SetEnabled(bool enabled) {
  std::lock_guard<std::mutex> lock(mutex_);
  enabled_ = enabled;
}

bool TileCache::enabled() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return enabled_;
}

TileCache::Stats TileCache::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Stats stats = stats_;
  stats.entries = static_cast<int64_t>(entries_.size());
  return stats;
}

void TileCache::EraseLocked(std::map<Key, Entry>::iterator it) {
  stats_.bytes -= static_cast<int64_t>(it->second.bytes);
  lru_.erase(it->second.lru);
  entries_.erase(it);
}

}  // namespace semedge::tiles
