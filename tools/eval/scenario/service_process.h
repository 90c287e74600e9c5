// A service program run as a child process, as an operator runs it: its output goes to a
// log file, its peak memory is read from /proc before it stops, and it is stopped with
// SIGTERM (graceful shutdown), SIGKILL after a grace period.
//
//   absl::StatusOr<std::unique_ptr<ServiceProcess>> ingest = ServiceProcess::Start(
//       "ingest", "build/bin/semedge-ingest", {"--listen=127.0.0.1:50051", ...}, "out/ingest.log");
//   ... (*ingest)->PeakRssMib() ...
//   (*ingest)->Stop();

#pragma once

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace semedge::eval {

class ServiceProcess {
 public:
  // The child has this process's environment plus `defaults` ("NAME=value"), each only where
  // this environment does not set that name.
  static absl::StatusOr<std::unique_ptr<ServiceProcess>> Start(const std::string& name,
                                                                const std::string& program,
                                                                const std::vector<std::string>& args,
                                                                const std::string& log_path,
                                                                std::vector<std::string> defaults = {});
  ~ServiceProcess();
  ServiceProcess(const ServiceProcess&) = delete;
  ServiceProcess& operator=(const ServiceProcess&) = delete;

  // False once the process has exited (then exit_status() says how).
  bool Running();
  // Peak resident memory so far (VmHWM), MiB; the last value read once it has exited.
  double PeakRssMib();
  // SIGTERM, then SIGKILL after `grace`; OK if it exited with status 0 or by SIGTERM.
  absl::Status Stop(std::chrono::milliseconds grace = std::chrono::seconds(10));
  // SIGKILL at once, as a crash would end it (fault tests); waits until it is gone.
  void Kill();

  const std::string& name() const { return name_; }
  const std::string& log_path() const { return log_path_; }
  pid_t pid() const { return pid_; }
  // The last lines of the log, for error messages.
  std::string LogTail(int lines = 20) const;

 private:
  ServiceProcess(std::string name, std::string log_path, pid_t pid)
      : name_(std::move(name)), log_path_(std::move(log_path)), pid_(pid) {}

  std::string name_;
  std::string log_path_;
  pid_t pid_;
  bool exited_ = false;
  int exit_status_ = 0;
  double peak_rss_mib_ = 0.0;
};

// A TCP port on 127.0.0.1 that was free a moment ago.
absl::StatusOr<int> PickFreePort();

}  // namespace semedge::eval
