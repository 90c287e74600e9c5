#include "common/db/embedded_postgis.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <pwd.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/db/connection.h"

namespace semedge::db {
namespace {

namespace fs = std::filesystem;

std::string NewestBinDir() {
  std::string best;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator("/usr/lib/postgresql", error)) {
    const fs::path bin = entry.path() / "bin";
    if (fs::exists(bin / "pg_ctl") && bin.string() > best) best = bin.string();
  }
  return best;
}

// Runs argv, as `user` when given (through runuser), with output to `log_path`. Returns the
// exit code, or -1 where the program could not run.
int Run(const std::vector<std::string>& argv, const std::string& user, const std::string& log_path) {
  std::vector<std::string> full;
  if (!user.empty()) full = {"runuser", "-u", user, "--"};
  full.insert(full.end(), argv.begin(), argv.end());
  std::vector<char*> args;
  for (std::string& arg : full) args.push_back(arg.data());
  args.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
      ::close(fd);
    }
    execvp(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string ReadTail(const std::string& path) {
  FILE* file = std::fopen(path.c_str(), "r");
  if (file == nullptr) return "";
  std::string content;
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file)) > 0) content.append(buffer, n);
  std::fclose(file);
  return content.size() > 2000 ? content.substr(content.size() - 2000) : content;
}

// A TCP port on 127.0.0.1 that nobody listens on now (the kernel's pick).
absl::StatusOr<int> FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return absl::InternalError("embedded postgis: cannot open a socket");
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  const bool bound = bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
                     getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  close(fd);
  if (!bound) return absl::InternalError("embedded postgis: no free port on 127.0.0.1");
  return static_cast<int>(ntohs(address.sin_port));
}

}  // namespace

EmbeddedPostgis::EmbeddedPostgis(Options options, std::string dir)
    : options_(std::move(options)), dir_(std::move(dir)) {}

absl::Status EmbeddedPostgis::RunTool(const std::string& tool, const std::vector<std::string>& args) const {
  std::vector<std::string> argv = {bin_dir_ + "/" + tool};
  argv.insert(argv.end(), args.begin(), args.end());
  const std::string user = geteuid() == 0 ? "postgres" : "";
  const std::string log = dir_ + "/tools.log";
  const int code = Run(argv, user, log);
  if (code != 0) {
    return absl::InternalError(
        absl::StrCat("embedded postgis: ", tool, " exited with ", code, ":\n", ReadTail(log)));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> EmbeddedPostgis::Start(const Options& options) {
  std::string pattern = (fs::temp_directory_path() / "semedge-pg-XXXXXX").string();
  if (mkdtemp(pattern.data()) == nullptr) {
    return absl::InternalError("embedded postgis: cannot create a temp dir");
  }
  std::unique_ptr<EmbeddedPostgis> pg(new EmbeddedPostgis(options, pattern));
  pg->bin_dir_ = options.bin_dir.empty() ? NewestBinDir() : options.bin_dir;
  if (pg->bin_dir_.empty()) {
    return absl::FailedPreconditionError(
        "embedded postgis: no PostgreSQL under /usr/lib/postgresql (run scripts/setup.sh)");
  }
  if (geteuid() == 0) {
    const passwd* postgres = getpwnam("postgres");
    if (postgres == nullptr) {
      return absl::FailedPreconditionError("embedded postgis: running as root, but no postgres user");
    }
    if (chown(pg->dir_.c_str(), postgres->pw_uid, postgres->pw_gid) != 0) {
      return absl::InternalError("embedded postgis: cannot hand the temp dir to postgres");
    }
  }
  absl::Status status = pg->RunTool(
      "initdb", {"-D", pg->dir_ + "/data", "-U", "postgres", "-A", "trust", "-E", "UTF8",
                 "--no-locale", "--no-sync"});
  if (!status.ok()) return status;
  // A port free a moment ago can be taken before the server binds it: then another.
  for (int attempt = 0; attempt < (options.listen_tcp ? 3 : 1); ++attempt) {
    if (options.listen_tcp) {
      absl::StatusOr<int> port = FreeLoopbackPort();
      if (!port.ok()) return port.status();
      pg->port_ = *port;
    }
    status = pg->Launch();
    if (status.ok()) break;
  }
  if (!status.ok()) return status;
  pg->conninfo_ = absl::StrCat("host=", pg->dir_, " port=", pg->port_, " user=postgres dbname=", options.database);

  absl::StatusOr<Connection> admin =
      Connection::Open(absl::StrCat("host=", pg->dir_, " port=", pg->port_, " user=postgres dbname=postgres"));
  if (!admin.ok()) return admin.status();
  absl::Status created = admin->ExecScript(absl::StrCat("CREATE DATABASE \"", options.database, "\""));
  if (!created.ok()) return created;
  absl::StatusOr<Connection> conn = Connection::Open(pg->conninfo_);
  if (!conn.ok()) return conn.status();
  created = conn->ExecScript("CREATE EXTENSION postgis");
  if (!created.ok()) return created;
  return pg;
}

absl::Status EmbeddedPostgis::Launch() {
  std::string settings = absl::StrCat("-c listen_addresses='", options_.listen_tcp ? "127.0.0.1" : "",
                                      "' -p ", port_, " -k ", dir_,
                                      " -c max_connections=", options_.max_connections,
                                      " -c shared_buffers=256MB");
  if (!options_.durable) {
    absl::StrAppend(&settings, " -c fsync=off -c full_page_writes=off -c synchronous_commit=off");
  }
  absl::Status status = RunTool(
      "pg_ctl", {"-D", dir_ + "/data", "-l", dir_ + "/server.log", "-w", "-t", "60", "-o", settings, "start"});
  if (!status.ok()) {
    return absl::InternalError(absl::StrCat(status.message(), "\n", ReadTail(dir_ + "/server.log")));
  }
  running_ = true;
  return absl::OkStatus();
}

absl::Status EmbeddedPostgis::Stop(bool fast) {
  if (!running_) return absl::OkStatus();
  absl::Status status =
      RunTool("pg_ctl", {"-D", dir_ + "/data", "-w", "-t", "60", "-m", fast ? "fast" : "immediate", "stop"});
  if (status.ok()) running_ = false;
  return status;
}

absl::Status EmbeddedPostgis::Restart() {
  if (running_) return absl::FailedPreconditionError("embedded postgis: already running");
  return Launch();
}

std::string EmbeddedPostgis::url() const {
  // libpq takes a socket directory as the host query parameter.
  return absl::StrCat("postgresql:///", options_.database, "?host=", dir_, "&port=", port_, "&user=postgres");
}

std::string EmbeddedPostgis::tcp_conninfo() const {
  if (!options_.listen_tcp) return "";
  return absl::StrCat("host=127.0.0.1 port=", port_, " user=postgres dbname=", options_.database);
}

EmbeddedPostgis::~EmbeddedPostgis() {
  (void)Stop(/*fast=*/true);
  std::error_code error;
  fs::remove_all(dir_, error);
}

}  // namespace semedge::db
