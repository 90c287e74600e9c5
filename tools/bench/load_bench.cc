// semedge-bench-load: semedge-ingest (its own process, default settings) under a fleet of
// concurrent vehicles for a fixed time, each uploading submaps back to back as fast as the
// service lets it, retrying with backoff as the uploader does. Measured: acknowledged uploads
// per second, upload latency (p50/p90/p99/max, retries included) beside the latency of a
// single vehicle on the idle service measured first in the same run, back-pressure
// (RESOURCE_EXHAUSTED retries), the ingest's peak memory, and whether every acknowledged
// submap is in the database exactly once.
//
//   semedge-bench-load --out build/bench/load.json [--vehicles 200] [--seconds 120]

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/uploader/uploader.h"
#include "common/auth/token.h"
#include "common/db/connection.h"
#include "common/db/embedded_postgis.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "tools/bench/bench_report.h"
#include "tools/eval/scenario/service_process.h"

ABSL_FLAG(std::string, out, "build/bench/load.json", "where to write the figures");
ABSL_FLAG(int, vehicles, 200, "vehicles uploading at once");
ABSL_FLAG(double, seconds, 120.0, "how long the fleet uploads, s");
ABSL_FLAG(double, baseline_seconds, 10.0, "how long the single vehicle of the baseline uploads, s");
ABSL_FLAG(double, submap_length_m, 150.0, "drive length of each submap, m");
ABSL_FLAG(std::string, ingest_flags, "", "extra flags for semedge-ingest, space separated");

namespace semedge {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr char kSecret[] = "load-bench-secret-0123456789";

// One vehicle's drive: a submap template whose id changes per upload.
class VehicleDrive {
 public:
  VehicleDrive(const std::string& vehicle_id, int index, double length_m) : vehicle_id_(vehicle_id) {
    submap::RandomSubmapOptions options;
    options.seed = 5000 + index;
    options.vehicle_id = vehicle_id;
    options.session_id = absl::StrCat(vehicle_id, "-s");
    options.length_m = length_m;
    // A fleet spread over a town: a few kilometres.
    options.latitude_deg = 47.13 + 0.002 * (index % 10);
    options.longitude_deg = 9.51 + 0.003 * ((index / 10) % 10);
    message_ = *submap::ToProto(submap::RandomSubmap(options));
  }
  // The next submap: its id and compressed bytes.
  std::pair<std::string, std::string> Next() {
    const std::string id = absl::StrCat(vehicle_id_, "-s:", sequence_);
    message_.set_submap_id(id);
    message_.set_sequence(sequence_++);
    std::string raw;
    message_.SerializeToString(&raw);
    return {id, *submap::Compress(raw, 3)};
  }

 private:
  std::string vehicle_id_;
  v1::Submap message_;
  uint32_t sequence_ = 0;
};

struct Tally {
  std::mutex mutex;
  std::vector<double> latencies_ms;
  std::set<std::string> acknowledged;
  int64_t bytes = 0;
  int64_t resource_exhausted = 0;
  int64_t unavailable = 0;
  int64_t failed = 0;
  int64_t duplicates = 0;
  std::string first_error;
};

// `vehicles` vehicles upload back to back until `seconds` have passed (an upload under way
// then is finished).
void Drive(const std::string& target, int vehicles, int first_index, double seconds, double length_m, Tally* tally,
           bool progress) {
  const auth::TokenAuthority authority(kSecret);
  const Clock::time_point end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int v = 0; v < vehicles; ++v) {
    threads.emplace_back([&, v] {
      const std::string vehicle_id = absl::StrCat("car-", first_index + v);
      VehicleDrive drive(vehicle_id, first_index + v, length_m);
      uploader::Uploader::Options options;
      options.seed = 17 + first_index + v;
      options.retry.max_attempts = 1000;
      options.retry.max_backoff = std::chrono::milliseconds(2000);
      options.attempt_timeout = std::chrono::seconds(60);
      grpc::ChannelArguments args;
      args.SetString("semedge.vehicle", vehicle_id);  // a connection of its own, as cars have
      uploader::Uploader client(grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args),
                                authority.Issue(vehicle_id), options);
      ++ready;
      while (Clock::now() < end) {
        auto [id, blob] = drive.Next();
        const Clock::time_point start = Clock::now();
        absl::StatusOr<uploader::UploadReceipt> receipt = client.Upload(id, vehicle_id, blob);
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
        std::lock_guard<std::mutex> lock(tally->mutex);
        if (receipt.ok()) {
          tally->latencies_ms.push_back(ms);
          tally->acknowledged.insert(id);
          tally->bytes += static_cast<int64_t>(blob.size());
          tally->resource_exhausted += receipt->resource_exhausted_retries;
          tally->unavailable += receipt->unavailable_retries;
          if (receipt->response.duplicate()) ++tally->duplicates;
        } else {
          ++tally->failed;
          if (tally->first_error.empty()) tally->first_error = receipt.status().ToString();
        }
      }
    });
  }
  if (progress) {
    const Clock::time_point start = Clock::now();
    while (Clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::seconds(1));
      std::lock_guard<std::mutex> lock(tally->mutex);
      std::fprintf(stderr, "\rbench load: %3.0f/%.0f s, %d vehicles, %zu acknowledged, %ld back-pressure retries   ",
                   std::chrono::duration<double>(Clock::now() - start).count(), seconds, ready.load(),
                   tally->acknowledged.size(), static_cast<long>(tally->resource_exhausted));
    }
    std::fprintf(stderr, "\n");
  }
  for (std::thread& t : threads) t.join();
}

// Resident memory of a process now (VmRSS), MiB.
double RssMib(pid_t pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return 0.0;
}

int Run() {
  const int vehicles = absl::GetFlag(FLAGS_vehicles);
  const double seconds = absl::GetFlag(FLAGS_seconds);
  const double length_m = absl::GetFlag(FLAGS_submap_length_m);
  const fs::path bin = fs::canonical(fs::path("/proc/self/exe")).parent_path();
  const fs::path work = fs::temp_directory_path() / absl::StrCat("semedge-bench-load-", getpid());
  fs::create_directories(work);
  {
    std::ofstream secret(work / "token_secret.txt");
    secret << kSecret << "\n";
  }

  db::EmbeddedPostgis::Options pg_options;
  pg_options.durable = true;
  absl::StatusOr<std::unique_ptr<db::EmbeddedPostgis>> pg = db::EmbeddedPostgis::Start(pg_options);
  if (!pg.ok()) {
    std::fprintf(stderr, "bench load: %s\n", std::string(pg.status().message()).c_str());
    return 1;
  }
  absl::StatusOr<int> port = eval::PickFreePort();
  if (!port.ok()) return 1;
  const std::string target = absl::StrCat("127.0.0.1:", *port);
  std::vector<std::string> args = {absl::StrCat("--listen=", target), absl::StrCat("--db_url=", (*pg)->conninfo()),
                                   absl::StrCat("--token_secret_file=", (work / "token_secret.txt").string()),
                                   "--log_level=warn"};
  for (absl::string_view flag : absl::StrSplit(absl::GetFlag(FLAGS_ingest_flags), ' ', absl::SkipEmpty())) {
    args.emplace_back(flag);
  }
  absl::StatusOr<std::unique_ptr<eval::ServiceProcess>> ingest =
      eval::ServiceProcess::Start("ingest", (bin / "semedge-ingest").string(), args, (work / "ingest.log").string());
  if (!ingest.ok()) {
    std::fprintf(stderr, "bench load: %s\n", std::string(ingest.status().message()).c_str());
    return 1;
  }
  auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  absl::Status healthy = absl::UnavailableError("not asked");
  for (int i = 0; i < 300 && !healthy.ok(); ++i) {
    healthy = uploader::CheckHealth(channel, "", std::chrono::milliseconds(500));
    if (!healthy.ok()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (!healthy.ok()) {
    std::fprintf(stderr, "bench load: ingest never became healthy: %s\n%s\n", healthy.ToString().c_str(),
                 (*ingest)->LogTail().c_str());
    return 1;
  }
  const pid_t ingest_pid = (*ingest)->pid();
  const double idle_rss_mib = RssMib(ingest_pid);

  // Baseline: one vehicle alone on the idle service.
  std::fprintf(stderr, "bench load: baseline, 1 vehicle for %.0f s\n", absl::GetFlag(FLAGS_baseline_seconds));
  Tally baseline;
  Drive(target, 1, 100000, absl::GetFlag(FLAGS_baseline_seconds), length_m, &baseline, false);

  std::fprintf(stderr, "bench load: %d vehicles for %.0f s against semedge-ingest (pid %d)\n", vehicles, seconds,
               ingest_pid);
  Tally load;
  std::atomic<bool> sampling{true};
  double max_rss_mib = 0.0;
  std::thread sampler([&] {
    while (sampling) {
      max_rss_mib = std::max(max_rss_mib, RssMib(ingest_pid));
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  });
  const Clock::time_point load_start = Clock::now();
  Drive(target, vehicles, 0, seconds, length_m, &load, isatty(STDERR_FILENO));
  const double load_s = std::chrono::duration<double>(Clock::now() - load_start).count();
  sampling = false;
  sampler.join();
  const double peak_rss_mib = (*ingest)->PeakRssMib();
  const bool still_running = (*ingest)->Running();

  // Nothing lost: every acknowledged id is stored, once.
  int64_t stored = -1;
  int64_t missing = -1;
  {
    absl::StatusOr<db::Connection> conn = db::Connection::Open((*pg)->conninfo());
    if (conn.ok()) {
      absl::StatusOr<db::Result> rows = conn->Exec("SELECT submap_id FROM submaps");
      if (rows.ok()) {
        std::set<std::string> ids;
        for (int r = 0; r < rows->rows(); ++r) ids.emplace(rows->Get(r, 0));
        stored = rows->rows();
        missing = 0;
        for (const std::set<std::string>* acknowledged : {&baseline.acknowledged, &load.acknowledged}) {
          for (const std::string& id : *acknowledged) missing += ids.count(id) == 0;
        }
      }
    }
  }
  (void)(*ingest)->Stop();

  const double base_p50 = bench::Percentile(baseline.latencies_ms, 0.50);
  const double base_p99 = bench::Percentile(baseline.latencies_ms, 0.99);
  const double p50 = bench::Percentile(load.latencies_ms, 0.50);
  const double p90 = bench::Percentile(load.latencies_ms, 0.90);
  const double p99 = bench::Percentile(load.latencies_ms, 0.99);
  const double max = bench::Percentile(load.latencies_ms, 1.0);
  const double uploads_per_s = load.acknowledged.size() / load_s;
  const double base_per_s = baseline.acknowledged.size() / absl::GetFlag(FLAGS_baseline_seconds);
  const int64_t acknowledged = static_cast<int64_t>(baseline.acknowledged.size() + load.acknowledged.size());

  std::printf("%-30s %14s %14s %8s\n", "", "1 vehicle", absl::StrCat(vehicles, " vehicles").c_str(), "ratio");
  std::printf("%-30s %14.1f %14.1f %8.2f\n", "acknowledged uploads/s", base_per_s, uploads_per_s,
              uploads_per_s / std::max(1e-9, base_per_s));
  std::printf("%-30s %14.1f %14.1f %8.1f\n", "upload latency p50, ms", base_p50, p50, p50 / std::max(1e-9, base_p50));
  std::printf("%-30s %14.1f %14.1f %8.1f\n", "upload latency p99, ms", base_p99, p99, p99 / std::max(1e-9, base_p99));
  std::printf("%-30s %14s %14.1f\n", "upload latency p90 / max, ms", "", p90);
  std::printf("%-30s %14s %14.1f\n", "", "", max);
  std::printf("back-pressure: %ld RESOURCE_EXHAUSTED retries, %ld UNAVAILABLE retries, %ld uploads failed for good\n",
              static_cast<long>(load.resource_exhausted), static_cast<long>(load.unavailable),
              static_cast<long>(load.failed + baseline.failed));
  std::printf("ingest memory: idle %.0f MiB, peak %.0f MiB (VmHWM; sampled VmRSS max %.0f MiB), limit 1024 MiB: %s\n",
              idle_rss_mib, peak_rss_mib, max_rss_mib, peak_rss_mib < 1024.0 ? "held" : "EXCEEDED");
  std::printf("lost: %ld of %ld acknowledged submaps missing (%ld stored, %ld duplicates); ingest %s\n",
              static_cast<long>(missing), static_cast<long>(acknowledged), static_cast<long>(stored),
              static_cast<long>(load.duplicates), still_running ? "still running" : "DIED");
  if (!load.first_error.empty()) std::printf("first final error: %s\n", load.first_error.c_str());

  bench::JsonReport report;
  report.Add("vehicles", vehicles);
  report.Add("seconds", load_s);
  report.Add("submap_length_m", length_m);
  report.Add("mean_submap_bytes", load.acknowledged.empty() ? 0.0 : double(load.bytes) / load.acknowledged.size());
  report.Add("acknowledged", static_cast<double>(acknowledged));
  report.Add("stored", static_cast<double>(stored));
  report.Add("lost", static_cast<double>(missing));
  report.Add("failed", static_cast<double>(load.failed + baseline.failed));
  report.Add("uploads_per_s", uploads_per_s);
  report.Add("mb_per_s", load.bytes / load_s / 1e6);
  report.Add("latency_p50_ms", p50);
  report.Add("latency_p90_ms", p90);
  report.Add("latency_p99_ms", p99);
  report.Add("latency_max_ms", max);
  report.Add("baseline_uploads_per_s", base_per_s);
  report.Add("baseline_latency_p50_ms", base_p50);
  report.Add("baseline_latency_p99_ms", base_p99);
  report.Add("latency_p50_ratio", p50 / std::max(1e-9, base_p50));
  report.Add("resource_exhausted_retries", static_cast<double>(load.resource_exhausted));
  report.Add("unavailable_retries", static_cast<double>(load.unavailable));
  report.Add("ingest_idle_rss_mib", idle_rss_mib);
  report.Add("ingest_peak_rss_mib", peak_rss_mib);
  report.Add("ingest_survived", still_running ? 1.0 : 0.0);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (!report.Write(out)) {
    std::fprintf(stderr, "bench load: cannot write %s\n", out.c_str());
    return 1;
  }
  std::printf("written: %s\n", out.c_str());
  fs::remove_all(work);
  return missing == 0 && still_running && load.failed + baseline.failed == 0 ? 0 : 1;
}

}  // namespace
}  // namespace semedge

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return semedge::Run();
}
