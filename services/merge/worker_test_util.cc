#include "services/merge/worker_test_util.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/submap/codec.h"
#include "common/util/logging.h"
#include "common/util/sha256.h"
#include "services/ingest/ingest_core.h"
#include "common/util/file.h"

namespace semedge::merge::testing {

namespace fs = std::filesystem;

absl::StatusOr<std::set<geo::TileKey>> IngestRecordedSubmaps(db::ConnectionPool* pool, const std::string& dir) {
  ingest::IngestCore core(ingest::IngestCore::Options(), pool, util::NullLogger());
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.path().extension() == ".submap") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  std::set<geo::TileKey> tiles;
  for (const fs::path& path : files) {
    absl::StatusOr<std::string> read = util::ReadFileToString(path.string());
    if (!read.ok()) return read.status();
    const std::string& blob = *read;
    absl::StatusOr<submap::Submap> submap = submap::DecodeCompressed(blob);
    if (!submap.ok()) return submap.status();
    const ingest::UploadMeta meta{submap->submap_id, submap->vehicle_id, util::Sha256Hex(blob), blob.size()};
    absl::StatusOr<ingest::IngestOutcome> outcome =
        core.Ingest(meta, blob, std::chrono::system_clock::now() + std::chrono::seconds(30));
    if (!outcome.ok()) return outcome.status();
    tiles.insert(outcome->tiles.begin(), outcome->tiles.end());
  }
  return tiles;
}

int64_t CountJobs(db::Connection& conn, const std::string& where) {
  absl::StatusOr<db::Result> rows = conn.Exec("SELECT count(*) FROM jobs WHERE " + where);
  return rows.ok() ? rows->GetInt64(0, 0) : -1;
}

bool WaitForJobs(db::Connection& conn, const std::string& kind, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (CountJobs(conn, absl::StrCat("kind = '", kind, "' AND state IN ('pending', 'running')")) == 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

absl::StatusOr<int64_t> KillWhileHoldingJob(db::Connection& conn,
                                            const std::string& kind,
                                            const std::string& owner,
                                            eval::ServiceProcess* process,
                                            std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    absl::StatusOr<db::Result> held =
        conn.Exec("SELECT job_id FROM jobs WHERE kind = $1 AND state = 'running' AND lease_owner = $2",
                  {db::Param::Text(kind), db::Param::Text(owner)});
    if (!held.ok()) return held.status();
    if (held->rows() > 0) {
      process->Kill();
      return held->GetInt64(0, 0);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return absl::DeadlineExceededError(absl::StrCat(owner, " never held a ", kind, " job:\n", process->LogTail()));
}

}  // namespace semedge::merge::testing
