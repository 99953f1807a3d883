// The dashboard's command lines as a user runs them (the real gpsfarm binary as a child process):
// `gpsfarm dashboard`, `gpsfarm coordinator --http` and the refusals of bad addresses by those and
// by `gpsfarm run --dashboard`; both processes answer `GET /%00%ff` with 400 and go on (a request
// that once ended them); `gpsfarm report` and `gpsfarm dashboard` on a read-only file system.
// Every wait is bounded.

#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include <gtest/gtest.h>

#include "gps/store/writer.h"
#include "gps/testing/dashboard_store.h"
#include "gps/testing/farm_process.h"
#include "gps/testing/subprocess.h"

namespace {

namespace fs = std::filesystem;
using gps::testing::ChildProcess;
using gps::testing::RunProcess;
using gps::testing::WaitFor;

class DashboardCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gps_dashboard_command_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "s.db").string();
    std::unique_ptr<gps::store::StoreWriter> store;
    ASSERT_TRUE(gps::store::StoreWriter::Open(db_, {}, &store).ok());
    ASSERT_TRUE(store->TouchWorker("w1", "h", 1, 1'700'000'000'000, "v").ok());
  }
  void TearDown() override { fs::remove_all(dir_); }

  // The first line of `file` once it is complete (the URL a command prints or writes).
  static std::string FirstLine(const fs::path& file) {
    std::string line;
    WaitFor(
        [&] {
          std::ifstream in(file);
          return std::getline(in, line) && line.rfind("http://", 0) == 0 && line.back() == '/';
        },
        20'000);
    return line;
  }
  static nlohmann::json Get(const std::string& url, const std::string& path) {
    const std::size_t colon = url.rfind(':');
    httplib::Client client("127.0.0.1", std::stoi(url.substr(colon + 1)));
    client.set_read_timeout(20, 0);
    const httplib::Result r = client.Get(path.c_str());
    EXPECT_TRUE(r && r->status == 200) << path;
    return r ? nlohmann::json::parse(r->body, nullptr, false) : nlohmann::json();
  }

  // Sends `request` as raw bytes (no client library re-encodes it) and returns what comes back
  // until the server closes (at most 20 s).
  static std::string Raw(const std::string& url, const std::string& request) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<std::uint16_t>(std::stoi(url.substr(url.rfind(':') + 1))));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
      close(fd);
      return "";
    }
    EXPECT_EQ(send(fd, request.data(), request.size(), MSG_NOSIGNAL),
              static_cast<ssize_t>(request.size()));
    std::string reply;
    char buffer[4096];
    for (pollfd p{fd, POLLIN, 0}; poll(&p, 1, 20'000) == 1;) {
      const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
      if (n <= 0) break;
      reply.append(buffer, static_cast<std::size_t>(n));
    }
    close(fd);
    return reply;
  }

  // The request that once ended both processes (an invalid UTF-8 path turned into JSON): a 400,
  // then the process still serves.
  static void ExpectTheBadPathRefused(const std::string& url, ChildProcess& process) {
    const std::string reply =
        Raw(url, "GET /%00%ff HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
    EXPECT_EQ(reply.rfind("HTTP/1.1 400 ", 0), 0u) << reply;
    const std::size_t body = reply.find("\r\n\r\n");
    ASSERT_NE(body, std::string::npos) << reply;
    const nlohmann::json error = nlohmann::json::parse(reply.substr(body + 4), nullptr, false);
    EXPECT_TRUE(error.contains("error")) << reply;
    EXPECT_EQ(process.Wait(200), -1) << "the process ended: " << process.Log();
    EXPECT_EQ(Get(url, "/api/info").value("read_only", false), true);
  }

  fs::path dir_;
  std::string db_;
};

TEST_F(DashboardCommand, ServesAStoreUntilTerminatedAndPrintsItsUrl) {
  const fs::path log = dir_ / "dashboard.log";
  ChildProcess dashboard(GPSFARM_BINARY, {"dashboard", "--db", db_, "--http", "127.0.0.1:0"}, log);
  const std::string url = FirstLine(log);
  ASSERT_FALSE(url.empty()) << dashboard.Log();
  EXPECT_EQ(Get(url, "/api/info")["source"], "store");
  EXPECT_EQ(Get(url, "/api/workers")["workers"][0]["name"], "w1");
  ExpectTheBadPathRefused(url, dashboard);
  dashboard.Signal(SIGTERM);
  EXPECT_EQ(dashboard.Wait(20'000), 0) << dashboard.Log();
  EXPECT_NE(dashboard.Log().find("serving " + db_ + " read-only at " + url), std::string::npos)
      << dashboard.Log();
}

TEST_F(DashboardCommand, RefusesWhatItCannotServe) {
  auto expect_usage = [&](const std::vector<std::string>& args, const std::string& message) {
    std::vector<std::string> argv = {GPSFARM_BINARY};
    argv.insert(argv.end(), args.begin(), args.end());
    const gps::testing::ProcessResult r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
  };
  expect_usage({"dashboard", "--db", (dir_ / "absent.db").string()}, "no store at this path");
  expect_usage({"dashboard", "--db", db_, "--http", "0.0.0.0:0"}, "not a loopback address");
  expect_usage({"dashboard", "--db", db_, "--http", "localhost"}, "is not an address HOST:PORT");
  expect_usage({"dashboard", "--db", db_, "--http", "127.0.0.1:0", "--token-file",
                (dir_ / "absent.token").string()},
               "no such file");
  // `run` checks its --dashboard before it starts anything.
  const fs::path sweep = dir_ / "tiny.yaml";
  std::ofstream(sweep)
      << "name: tiny\nseeds: 1\ndefaults:\n  iterations: 1\nexperiments:\n  A: {}\n";
  expect_usage(
      {"run", sweep.string(), "--db", (dir_ / "tiny.db").string(), "--dashboard", "0.0.0.0:0"},
      "--dashboard 0.0.0.0:0 is not a loopback address");
  expect_usage({"run", sweep.string(), "--db", (dir_ / "tiny.db").string(), "--dashboard", "x"},
               "--dashboard: 'x' is not an address");
  EXPECT_FALSE(fs::exists(dir_ / "tiny.db"));
  // The coordinator refuses it too (and exits before it serves the farm).
  expect_usage({"coordinator", "--db", (dir_ / "c.db").string(), "--bind", "tcp://127.0.0.1:*",
                "--http", "0.0.0.0:0"},
               "not a loopback address");
}

TEST_F(DashboardCommand, TheCoordinatorServesItWithItsLiveState) {
  const fs::path log = dir_ / "coordinator.log";
  ChildProcess coordinator(GPSFARM_BINARY,
                           {"coordinator", "--db", db_, "--bind", "tcp://127.0.0.1:*", "--http",
                            "127.0.0.1:0", "--http-url-file", (dir_ / "url").string()},
                           log);
  const std::string url = FirstLine(dir_ / "url");
  ASSERT_FALSE(url.empty()) << coordinator.Log();
  EXPECT_EQ(Get(url, "/api/info")["source"], "coordinator");
  const nlohmann::json workers = Get(url, "/api/workers");
  EXPECT_EQ(workers["source"], "coordinator");
  EXPECT_EQ(workers["endpoint"].get<std::string>().rfind("tcp://127.0.0.1:", 0), 0u);
  EXPECT_TRUE(workers["workers"].empty());  // none connected (w1 is only in the store)
  EXPECT_NE(coordinator.Log().find("dashboard at " + url), std::string::npos);
  ExpectTheBadPathRefused(url, coordinator);
  coordinator.Signal(SIGTERM);
  EXPECT_EQ(coordinator.Wait(20'000), 0) << coordinator.Log();
}

}  // namespace

// An archived store on a read-only file system (docs/store-schema.md, "Reading a store"): a tmpfs
// this test mounts, the store written on it, then `mount -o remount,ro`; `gpsfarm report` and
// `gpsfarm dashboard` read it (immutable, nothing can be created beside it), and a store whose
// writer left its write-ahead log behind is read from a private copy with the log's commits. As
// root (CI is); skipped with the reason otherwise. Unmounted in the teardown.
class ReadOnlyFileSystem : public DashboardCommand {
 protected:
  void SetUp() override {
    DashboardCommand::SetUp();
    if (geteuid() != 0) GTEST_SKIP() << "mounting a tmpfs needs root";
    mount_ = fs::temp_directory_path() / ("gps_ro_store_" + std::to_string(getpid()));
    fs::create_directories(mount_);
    if (mount("tmpfs", mount_.c_str(), "tmpfs", 0, "size=16m,mode=0755") != 0) {
      const int error = errno;
      fs::remove(mount_);
      GTEST_SKIP() << "cannot mount a tmpfs here: " << std::strerror(error);
    }
    mounted_ = true;
    out_ = fs::temp_directory_path() / ("gps_ro_report_" + std::to_string(getpid()));
    fs::remove_all(out_);
  }
  void TearDown() override {
    if (mounted_) {
      EXPECT_EQ(umount2(mount_.c_str(), MNT_DETACH), 0) << std::strerror(errno);
    }
    if (!mount_.empty()) fs::remove(mount_);
    if (!out_.empty()) fs::remove_all(out_);
    DashboardCommand::TearDown();
  }
  void RemountReadOnly() {
    ASSERT_EQ(mount(nullptr, mount_.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, nullptr), 0)
        << std::strerror(errno);
    std::ofstream probe(mount_ / "probe");
    ASSERT_FALSE(probe.good()) << "the file system still takes writes";
  }
  // `gpsfarm report` of `db` succeeds and its iterations.csv has a row per (experiment, iteration).
  void ExpectReport(const std::string& db) {
    const gps::testing::ProcessResult r =
        RunProcess({GPSFARM_BINARY, "report", "--db", db, "--out", out_.string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::ifstream csv(out_ / "iterations.csv");
    int lines = 0;
    for (std::string line; std::getline(csv, line);) ++lines;
    EXPECT_EQ(lines, 1 + 3) << "header and CTRL's 3 iterations (RAND has no done seed)";
  }

  fs::path mount_, out_;
  bool mounted_ = false;
};

TEST_F(ReadOnlyFileSystem, ReportAndDashboardReadAnArchivedStore) {
  const std::string db = (mount_ / "archived.db").string();
  ASSERT_TRUE(gps::testing::WriteDashboardStore(db).ok());  // closed: checkpointed, no log left
  ASSERT_FALSE(fs::exists(db + "-wal"));
  RemountReadOnly();
  ExpectReport(db);

  const fs::path log = out_ / "dashboard.log";
  ChildProcess dashboard(GPSFARM_BINARY, {"dashboard", "--db", db, "--http", "127.0.0.1:0"}, log);
  const std::string url = FirstLine(log);
  ASSERT_FALSE(url.empty()) << dashboard.Log();
  const nlohmann::json job = Get(url, "/api/job?id=" + gps::testing::DashboardJobId(0, 0));
  ASSERT_EQ(job["iterations"].size(), 3u) << job.dump();
  EXPECT_EQ(job["iterations"][2]["iteration"], 3);
  dashboard.Signal(SIGTERM);
  EXPECT_EQ(dashboard.Wait(20'000), 0) << dashboard.Log();
  EXPECT_FALSE(fs::exists(db + "-shm"));
}

TEST_F(ReadOnlyFileSystem, AWriteAheadLogLeftBehindIsRead) {
  // A writer still holds the store open (as a coordinator killed mid-run would have left it): its
  // commits are in the -wal. The store and the log are copied onto the file system that becomes
  // read-only, without the -shm.
  const fs::path work = out_ / "live";
  fs::create_directories(work);
  const std::string live = (work / "live.db").string();
  ASSERT_TRUE(gps::testing::WriteDashboardStore(live).ok());
  std::unique_ptr<gps::store::StoreWriter> writer;
  ASSERT_TRUE(gps::store::StoreWriter::Open(live, {}, &writer).ok());
  ASSERT_TRUE(writer->TouchWorker("only-in-the-log", "h", 1, 1'700'000'100'000).ok());
  const std::string db = (mount_ / "left.db").string();
  fs::copy_file(live, db);
  fs::copy_file(live + "-wal", db + "-wal");
  ASSERT_GT(fs::file_size(db + "-wal"), 0u);
  writer.reset();
  RemountReadOnly();
  ExpectReport(db);

  const fs::path log = out_ / "dashboard.log";
  ChildProcess dashboard(GPSFARM_BINARY, {"dashboard", "--db", db, "--http", "127.0.0.1:0"}, log);
  const std::string url = FirstLine(log);
  ASSERT_FALSE(url.empty()) << dashboard.Log();
  bool found = false;
  const nlohmann::json workers = Get(url, "/api/workers");
  for (const nlohmann::json& w : workers["workers"]) {
    found = found || w["name"] == "only-in-the-log";
  }
  EXPECT_TRUE(found) << "the log's commit is part of the store: " << workers.dump();
  dashboard.Signal(SIGTERM);
  EXPECT_EQ(dashboard.Wait(20'000), 0) << dashboard.Log();
}
