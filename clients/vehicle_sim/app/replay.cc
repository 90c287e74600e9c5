#include "clients/vehicle_sim/app/replay.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/auth/token.h"
#include "common/submap/codec.h"
#include "common/submap/submap_geometry.h"
#include "common/util/file.h"

namespace semedge::vehicle_sim {
namespace {

namespace fs = std::filesystem;

// A one-line progress bar, redrawn in place.
class ProgressBar {
 public:
  ProgressBar(int total, bool enabled) : total_(total), enabled_(enabled && isatty(STDERR_FILENO)) {}
  void Update(int done, uint64_t bytes, int retries, int rejected) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    constexpr int kWidth = 30;
    const int filled = total_ > 0 ? done * kWidth / total_ : kWidth;
    std::fprintf(stderr, "\r[%s%s] %d/%d submaps  %.1f MB  %d retries  %d rejected ",
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, ' ').c_str(), done, total_,
                 bytes / 1e6, retries, rejected);
    if (done == total_) std::fprintf(stderr, "\n");
  }

 private:
  int total_;
  bool enabled_;
  std::chrono::steady_clock::time_point last_;
};

}  // namespace

absl::StatusOr<std::vector<RecordedSubmap>> ListRecordedSubmaps(const std::string& dir) {
  const fs::path root = fs::path(dir) / "submaps";
  std::error_code error;
  if (!fs::is_directory(root, error)) {
    return absl::NotFoundError(absl::StrCat(root.string(), ": no such directory (not a recording?)"));
  }
  std::vector<RecordedSubmap> submaps;
  for (const auto& vehicle : fs::directory_iterator(root)) {
    if (!vehicle.is_directory()) continue;
    for (const auto& file : fs::directory_iterator(vehicle.path())) {
      if (file.path().extension() == ".submap") {
        submaps.push_back({vehicle.path().filename().string(), file.path().string()});
      }
    }
  }
  std::sort(submaps.begin(), submaps.end(), [](const RecordedSubmap& a, const RecordedSubmap& b) {
    return std::tie(a.vehicle_id, a.path) < std::tie(b.vehicle_id, b.path);
  });
  if (submaps.empty()) return absl::NotFoundError(absl::StrCat(root.string(), ": no submaps"));
  return submaps;
}

std::string ReplaySummary::BriefReport() const {
  std::string report = absl::StrFormat(
      "%d submaps: %d uploaded, %d duplicates, %d rejected, %d retries; %.2f MB for %.2f km = %.1f KB/km; "
      "%.1f s (%.1f submaps/s)",
      submaps, uploaded, duplicates, rejected, retries, bytes / 1e6, km, bytes_per_km() / 1e3, seconds,
      seconds > 0 ? submaps / seconds : 0.0);
  for (const auto& [code, rejection] : rejections) {
    absl::StrAppend(&report, "\n  ", code, " x", rejection.first, ": ", rejection.second);
  }
  return report;
}

absl::Status FleetReplayer::Options::Validate() const {
  if (target.empty()) return absl::InvalidArgumentError("target: empty");
  if (vehicles < 1) return absl::InvalidArgumentError("vehicles: need at least 1");
  if (rate < 0) return absl::InvalidArgumentError("rate: must not be negative");
  if (token_secret.size() < 16) return absl::InvalidArgumentError("token secret: need at least 16 bytes");
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count) {
    return absl::InvalidArgumentError(
        absl::StrCat("shard: ", shard_index, "/", shard_count, ", need 0 <= index < count"));
  }
  return absl::OkStatus();
}

absl::StatusOr<ReplaySummary> FleetReplayer::Replay(const std::vector<RecordedSubmap>& submaps) const {
  if (absl::Status valid = options_.Validate(); !valid.ok()) return valid;
  const auth::TokenAuthority authority(options_.token_secret);

  // Vehicles, each with its submaps in order, dealt to the uploading slots.
  std::map<std::string, std::vector<const RecordedSubmap*>> by_vehicle;
  for (const RecordedSubmap& submap : submaps) by_vehicle[submap.vehicle_id].push_back(&submap);
  std::vector<const std::vector<const RecordedSubmap*>*> queue;
  int index = 0;
  int shard_submaps = 0;
  for (const auto& [vehicle, list] : by_vehicle) {
    if (index++ % options_.shard_count != options_.shard_index) continue;
    queue.push_back(&list);
    shard_submaps += static_cast<int>(list.size());
  }

  ReplaySummary summary;
  summary.submaps = shard_submaps;
  std::mutex mutex;
  std::atomic<size_t> next_vehicle{0};
  std::atomic<int> done{0};
  ProgressBar progress(summary.submaps, options_.progress);
  const auto start = std::chrono::steady_clock::now();
  auto credentials = options_.credentials ? options_.credentials : grpc::InsecureChannelCredentials();

  auto worker = [&](int slot) {
    for (size_t v = next_vehicle++; v < queue.size(); v = next_vehicle++) {
      const std::string& vehicle_id = (*queue[v]).front()->vehicle_id;
      uploader::Uploader::Options upload = options_.upload;
      upload.seed = options_.upload.seed + 7919 * slot + v;
      grpc::ChannelArguments args;
      // A channel of its own per vehicle, as separate cars have.
      args.SetString("semedge.vehicle", vehicle_id);
      uploader::Uploader client(grpc::CreateCustomChannel(options_.target, credentials, args),
                                authority.Issue(vehicle_id), upload);
      auto next_slot = std::chrono::steady_clock::now();
      for (const RecordedSubmap* submap : *queue[v]) {
        if (options_.rate > 0) {
          std::this_thread::sleep_until(next_slot);
          next_slot += std::chrono::microseconds(static_cast<int64_t>(1e6 / options_.rate));
        }
        absl::StatusOr<std::string> blob = util::ReadFileToString(submap->path);
        absl::StatusOr<submap::Submap> decoded =
            blob.ok() ? submap::DecodeCompressed(*blob) : absl::StatusOr<submap::Submap>(blob.status());
        absl::StatusOr<uploader::UploadReceipt> receipt =
            decoded.ok() ? client.Upload(decoded->submap_id, vehicle_id, *blob)
                         : absl::StatusOr<uploader::UploadReceipt>(decoded.status());
        std::lock_guard<std::mutex> lock(mutex);
        if (receipt.ok()) {
          ++(receipt->response.duplicate() ? summary.duplicates : summary.uploaded);
          summary.retries += receipt->attempts - 1;
          summary.bytes += blob->size();
          summary.km += submap::TrackLengthMeters(*decoded) / 1000.0;
        } else {
          ++summary.rejected;
          auto& rejection = summary.rejections[absl::StatusCodeToString(receipt.status().code())];
          if (rejection.first++ == 0) rejection.second = absl::StrCat(submap->path, ": ", receipt.status().message());
        }
        progress.Update(++done, summary.bytes, summary.retries, summary.rejected);
      }
    }
  };
  std::vector<std::thread> threads;
  for (int slot = 0; slot < options_.vehicles; ++slot) threads.emplace_back(worker, slot);
  for (std::thread& thread : threads) thread.join();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace semedge::vehicle_sim
