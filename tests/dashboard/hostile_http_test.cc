// The dashboard's HTTP surface under hostile requests (docs/dashboard.md "Security"), against the
// real processes a user runs: `gpsfarm dashboard --db` and `gpsfarm coordinator --http`, over
// loopback, on a store whose worker names and failure reasons are not UTF-8
// (gps/testing/dashboard_store.h). A few thousand requests: invalid UTF-8 and percent-encoded
// bytes in every path segment, query key and value and header; numbers out of range for every
// API parameter; traversal; huge and many headers; bodies on GET; pipelined and 1-byte-split
// requests; Range headers; unterminated requests; many slow clients. Every reply must be a valid
// HTTP response with status 2xx, 3xx or 4xx, a body that is UTF-8 and, for JSON, parses; pipelined
// requests are answered in order and a body is never answered as a request. Meanwhile a normal
// client is answered within the documented bound, and at the end the process still runs. The
// failures are counted by class, so the same test measures any server put behind the dashboard.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "gps/base/text.h"
#include "gps/testing/dashboard_store.h"
#include "gps/testing/farm_process.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using gps::testing::ChildProcess;
using gps::testing::DashboardJobId;
using gps::testing::WaitFor;

// The documented bound on a normal client's wait while others misbehave (docs/dashboard.md
// "Security"); a correctness bound, generous for a loaded machine, not a benchmark.
constexpr double kNormalBoundS = 5.0;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    close(fd);
    return -1;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return fd;
}

// Sends all of `bytes` (false when the server closed or stopped reading for `timeout_ms`).
bool SendAll(int fd, const std::string& bytes, int timeout_ms = 5000) {
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    pollfd p{fd, POLLOUT, 0};
    if (poll(&p, 1, timeout_ms) != 1) return false;
    const ssize_t n = send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return false;
    sent += static_cast<std::size_t>(n);
  }
  return true;
}

// Reads until the server closes, `timeout_ms` passes, or `enough` says the bytes are complete.
std::string ReadUntilClosed(int fd, int timeout_ms,
                            const std::function<bool(const std::string&)>& enough = nullptr,
                            bool* closed = nullptr) {
  std::string out;
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  char buffer[65536];
  if (closed) *closed = false;
  while (Clock::now() < deadline) {
    const int left = static_cast<int>(
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count());
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, std::max(1, left)) != 1) break;
    const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
    if (n <= 0) {
      if (closed) *closed = true;
      break;
    }
    out.append(buffer, static_cast<std::size_t>(n));
    if (enough && enough(out)) break;
  }
  return out;
}

struct Response {
  int status = 0;
  std::map<std::string, std::string> headers;  // names lower-case
  std::string body;
  std::string Header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? "" : it->second;
  }
};

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Parses one response at `*pos` of `bytes`. 1: parsed (pos advanced), 0: incomplete, -1: not HTTP
// (`why` says what). A response without length runs to the end of the bytes.
int ParseResponse(const std::string& bytes, std::size_t* pos, bool head, Response* out,
                  std::string* why, bool closed) {
  const std::size_t end = bytes.find("\r\n\r\n", *pos);
  if (end == std::string::npos) {
    if (bytes.size() - *pos > 65536) return *why = "a response head over 64 KB", -1;
    return 0;
  }
  std::istringstream head_lines(bytes.substr(*pos, end - *pos));
  std::string line;
  std::getline(head_lines, line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line.size() < 12 || line.compare(0, 7, "HTTP/1.") != 0 || line[8] != ' ' ||
      !std::isdigit(static_cast<unsigned char>(line[9])) ||
      !std::isdigit(static_cast<unsigned char>(line[10])) ||
      !std::isdigit(static_cast<unsigned char>(line[11]))) {
    return *why = "status line '" + gps::Excerpt(line, 60) + "'", -1;
  }
  *out = Response();
  out->status = std::stoi(line.substr(9, 3));
  while (std::getline(head_lines, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::size_t colon = line.find(':');
    if (colon == std::string::npos || colon == 0) {
      return *why = "header line '" + gps::Excerpt(line, 60) + "'", -1;
    }
    std::string value = line.substr(colon + 1);
    while (!value.empty() && value.front() == ' ') value.erase(value.begin());
    out->headers[Lower(line.substr(0, colon))] = value;
  }
  std::size_t body_start = end + 4;
  const bool no_body = head || out->status == 304 || out->status == 204 || out->status / 100 == 1;
  if (no_body) {
    *pos = body_start;
    return 1;
  }
  if (Lower(out->Header("transfer-encoding")).find("chunked") != std::string::npos) {
    std::size_t at = body_start;
    for (;;) {
      const std::size_t eol = bytes.find("\r\n", at);
      if (eol == std::string::npos) return 0;
      std::size_t size = 0;
      try {
        size = std::stoul(bytes.substr(at, eol - at), nullptr, 16);
      } catch (const std::exception&) {
        return *why = "a bad chunk size", -1;
      }
      if (bytes.size() < eol + 2 + size + 2) return 0;
      out->body.append(bytes, eol + 2, size);
      at = eol + 2 + size + 2;
      if (size == 0) break;
    }
    *pos = at;
    return 1;
  }
  const std::string length = out->Header("content-length");
  if (length.empty()) {
    if (!closed) return 0;
    out->body = bytes.substr(body_start);
    *pos = bytes.size();
    return 1;
  }
  std::size_t n = 0;
  try {
    n = std::stoul(length);
  } catch (const std::exception&) {
    return *why = "Content-Length '" + gps::Excerpt(length) + "'", -1;
  }
  if (bytes.size() < body_start + n) return 0;
  out->body = bytes.substr(body_start, n);
  *pos = body_start + n;
  return 1;
}

// What one reply must be: a status the dashboard documents (5xx only when `allow_5xx`), a body
// that is UTF-8 for text and parses for JSON. Empty: fine; otherwise the failure.
std::string CheckReply(const Response& r, bool head = false, bool allow_5xx = false) {
  if (r.status < 200 || r.status >= 600) return "status " + std::to_string(r.status);
  // 505: libmicrohttpd's answer to an HTTP version other than 1.0 and 1.1 (documented).
  if (r.status >= 500 && r.status != 505 && !allow_5xx) {
    return "status " + std::to_string(r.status) + ": " + gps::Excerpt(r.body, 120);
  }
  const std::string type = r.Header("content-type");
  const bool text =
      type.find("json") != std::string::npos || type.find("text") != std::string::npos ||
      type.find("svg") != std::string::npos || type.find("javascript") != std::string::npos;
  if (head) return "";  // no body to check
  if (text && !gps::IsUtf8(r.body)) return "a " + type + " body that is not UTF-8";
  if (type.find("application/json") != std::string::npos &&
      nlohmann::json::parse(r.body, nullptr, false).is_discarded()) {
    return "a JSON body that does not parse: " + gps::Excerpt(r.body, 120);
  }
  for (const auto& [name, value] : r.headers) {
    if (!gps::IsUtf8(value)) return "header " + name + " is not UTF-8";
  }
  return "";
}

// The two processes that serve the dashboard, restarted when a request has killed them (that is
// counted as a crash of the request's class).
class Server {
 public:
  Server(bool coordinator, fs::path dir, std::string db)
      : coordinator_(coordinator), dir_(std::move(dir)), db_(std::move(db)) {}

  bool Start() {
    const fs::path url_file = dir_ / (coordinator_ ? "coordinator.url" : "dashboard.url");
    fs::remove(url_file);
    log_ = dir_ / (std::string(coordinator_ ? "coordinator" : "dashboard") + "." +
                   std::to_string(++starts_) + ".log");
    std::vector<std::string> args;
    if (coordinator_) {
      args = {"coordinator",       "--db",   db_,           "--bind",
              "tcp://127.0.0.1:*", "--http", "127.0.0.1:0", "--http-url-file",
              url_file.string()};
    } else {
      args = {"dashboard", "--db", db_, "--http", "127.0.0.1:0"};
    }
    // The dashboard prints its URL as the first line of its output.
    const fs::path source = coordinator_ ? url_file : log_;
    // GPS_HOSTILE_HTTP_BINARY: another build's gpsfarm (to measure another server the same way).
    const char* binary = std::getenv("GPS_HOSTILE_HTTP_BINARY");
    process_ =
        std::make_unique<ChildProcess>(binary != nullptr ? binary : GPSFARM_BINARY, args, log_);
    std::string line;
    WaitFor(
        [&] {
          std::ifstream in(source);
          return std::getline(in, line) && line.rfind("http://", 0) == 0 && line.back() == '/';
        },
        30'000);
    if (line.empty()) return false;
    port_ = std::stoi(line.substr(line.rfind(':') + 1));
    return true;
  }
  // Whether the process ended (and then: started again).
  bool DiedAndRestarted() {
    if (process_->Wait(0) < 0) return false;
    last_death_ = process_->Log();
    Start();
    return true;
  }
  bool alive() { return process_->Wait(0) < 0; }
  int port() const { return port_; }
  std::string name() const { return coordinator_ ? "coordinator --http" : "dashboard"; }
  std::string last_death() const { return last_death_; }
  std::string Log() const { return process_->Log(); }
  void Stop() {
    process_->Signal(SIGTERM);
    process_->Wait(20'000);
  }
  // The child's peak resident memory so far [kB] (VmHWM), 0 if unknown.
  long PeakRssKb() const { return StatusField("VmHWM:"); }
  long RssKb() const { return StatusField("VmRSS:"); }

 private:
  long StatusField(const std::string& field) const {
    std::ifstream in("/proc/" + std::to_string(process_->pid()) + "/status");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind(field, 0) == 0) return std::stol(line.substr(field.size()));
    }
    return 0;
  }

  bool coordinator_;
  fs::path dir_;
  std::string db_;
  fs::path log_;
  std::unique_ptr<ChildProcess> process_;
  int port_ = 0;
  int starts_ = 0;
  std::string last_death_;
};

// Counts failures by class, keeps a few examples of each.
class Tally {
 public:
  void Fail(const std::string& klass, const std::string& what) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto& [count, examples] = failures_[klass];
    ++count;
    if (examples.size() < 4) examples.push_back(gps::Excerpt(what, 300));
  }
  void Count(const std::string& klass) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++requests_[klass];
  }
  int total() const {
    int n = 0;
    for (const auto& [klass, entry] : failures_) n += entry.first;
    return n;
  }
  std::string Summary(const std::string& server) const {
    std::ostringstream out;
    int requests = 0;
    for (const auto& [klass, n] : requests_) requests += n;
    out << server << ": " << total() << " failures in " << requests << " hostile requests\n";
    for (const auto& [klass, n] : requests_) {
      const auto it = failures_.find(klass);
      out << "  " << klass << ": " << (it == failures_.end() ? 0 : it->second.first) << " of " << n
          << "\n";
      if (it != failures_.end()) {
        for (const std::string& e : it->second.second) out << "      e.g. " << e << "\n";
      }
    }
    for (const auto& [klass, entry] : failures_) {
      if (requests_.count(klass) == 0) {
        out << "  " << klass << ": " << entry.first << "\n";
        for (const std::string& e : entry.second) out << "      e.g. " << e << "\n";
      }
    }
    return out.str();
  }

 private:
  mutable std::mutex mutex_;
  std::map<std::string, std::pair<int, std::vector<std::string>>> failures_;
  std::map<std::string, int> requests_;
};

// One connection's worth of hostile bytes and what must come back.
struct Case {
  std::string klass;
  std::string bytes;
  int expected = 1;                       // replies that must come back (in order)
  std::vector<bool> head;                 // per reply: the request was HEAD
  std::vector<std::string> must_contain;  // per reply: a text its body holds ("" none)
  int status = 0;                         // if not 0: the status every reply must have
  std::size_t split = 0;                  // send in pieces of this many bytes (0: at once)
  std::size_t max_body = 0;  // if not 0: at most this many body bytes in all (no amplification)
  // Not empty: a known limit of libmicrohttpd 0.9.75's parser (docs/dashboard.md "Security"); a
  // failure is reported, not counted.
  std::string tolerated;
};

std::string Request(const std::string& target, const std::string& extra_headers = "",
                    bool close = true, const std::string& method = "GET") {
  return method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra_headers +
         (close ? "Connection: close\r\n" : "") + "\r\n";
}

class HostileHttp : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gps_hostile_http_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "mini.db").string();
    const gps::Status s = gps::testing::WriteDashboardStore(db_);
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Sends one case on a fresh connection and checks what comes back.
  void Run(Server& server, const Case& c, Tally& counted) {
    Tally ignored;
    Tally& tally = c.tolerated.empty() ? counted : ignored;
    counted.Count(c.klass);
    struct Report {
      const Case& c;
      Tally& ignored;
      ~Report() {
        if (ignored.total() > 0) {
          std::printf("  tolerated, as documented (%s): %s\n", c.tolerated.c_str(),
                      gps::Excerpt(c.bytes, 60).c_str());
        }
      }
    } report{c, ignored};
    const int fd = Connect(server.port());
    if (fd < 0) {
      tally.Fail(c.klass, "cannot connect");
      return;
    }
    bool sent = true;
    if (c.split == 0) {
      sent = SendAll(fd, c.bytes);
    } else {
      for (std::size_t i = 0; i < c.bytes.size() && sent; i += c.split) {
        sent = SendAll(fd, c.bytes.substr(i, c.split));
      }
    }
    std::vector<Response> replies;
    std::string failure;
    bool closed = false;
    std::size_t pos = 0;
    std::string bytes;
    // Parse as they come; stop at the expected count (then look briefly for anything extra).
    const auto parse = [&](const std::string& got, bool at_end) {
      for (;;) {
        Response r;
        const bool head = replies.size() < c.head.size() && c.head[replies.size()];
        const int status = ParseResponse(got, &pos, head, &r, &failure, at_end);
        if (status <= 0) return;
        if (r.status / 100 == 1) continue;  // 100 Continue: an interim reply, not an answer
        replies.push_back(std::move(r));
      }
    };
    bytes = ReadUntilClosed(
        fd, 15'000,
        [&](const std::string& got) {
          parse(got, false);
          return !failure.empty() || static_cast<int>(replies.size()) >= c.expected;
        },
        &closed);
    if (failure.empty() && static_cast<int>(replies.size()) >= c.expected && !closed) {
      // Anything more is a reply to a request nobody sent (a body read as a request).
      bool then_closed = false;
      const std::string more = ReadUntilClosed(fd, 200, nullptr, &then_closed);
      bytes += more;
      parse(bytes, then_closed);
      closed = then_closed;
    } else if (closed) {
      parse(bytes, true);
    }
    close(fd);
    if (failure.empty() && closed && pos < bytes.size()) {
      failure = "bytes after the last reply: " + gps::Excerpt(bytes.substr(pos), 80);
    }
    if (!failure.empty()) {
      tally.Fail(c.klass, "not HTTP (" + failure + ") for " + gps::Excerpt(c.bytes, 120));
      return;
    }
    const bool dropped_after_close = !replies.empty() &&
                                     Lower(replies.back().Header("connection")) == "close" &&
                                     replies.back().status >= 400;
    if (static_cast<int>(replies.size()) < c.expected && !dropped_after_close) {
      tally.Fail(c.klass, std::to_string(replies.size()) + " of " + std::to_string(c.expected) +
                              " replies (" + (sent ? "" : "send failed, ") +
                              (closed ? "closed" : "timed out") + ") for " +
                              gps::Excerpt(c.bytes, 120));
      return;
    }
    if (static_cast<int>(replies.size()) > c.expected) {
      tally.Fail(c.klass, std::to_string(replies.size()) + " replies to " +
                              std::to_string(c.expected) + " requests for " +
                              gps::Excerpt(c.bytes, 120));
      return;
    }
    std::size_t body_bytes = 0;
    for (const Response& r : replies) body_bytes += r.body.size();
    if (c.max_body != 0 && body_bytes > c.max_body) {
      tally.Fail(c.klass, std::to_string(body_bytes) + " bytes of replies to " +
                              std::to_string(c.bytes.size()) + " bytes of request " +
                              gps::Excerpt(c.bytes, 120));
      return;
    }
    for (std::size_t i = 0; i < replies.size(); ++i) {
      const std::string why = CheckReply(replies[i], i < c.head.size() && c.head[i]);
      if (!why.empty()) {
        tally.Fail(c.klass, why + " for " + gps::Excerpt(c.bytes, 120));
        return;
      }
      if (c.status != 0 && replies[i].status != c.status) {
        tally.Fail(c.klass, "status " + std::to_string(replies[i].status) + " instead of " +
                                std::to_string(c.status) + " for " + gps::Excerpt(c.bytes, 120));
        return;
      }
      if (i < c.must_contain.size() && !c.must_contain[i].empty() &&
          replies[i].body.find(c.must_contain[i]) == std::string::npos) {
        tally.Fail(c.klass, "reply " + std::to_string(i + 1) + " lacks '" + c.must_contain[i] +
                                "' (out of order?) for " + gps::Excerpt(c.bytes, 120));
        return;
      }
    }
  }

  // Runs `cases`, restarting the server after a crash (counted against the case's class).
  void RunAll(Server& server, const std::vector<Case>& cases, Tally& tally) {
    for (const Case& c : cases) {
      Run(server, c, tally);
      if (server.DiedAndRestarted()) {
        tally.Fail(
            "crash",
            c.klass + ": " + gps::Excerpt(c.bytes, 80) + " -> " +
                gps::Excerpt(server.last_death().substr(server.last_death().size() > 300
                                                            ? server.last_death().size() - 300
                                                            : 0),
                             300));
      }
    }
  }

  static std::vector<Case> HostileCases();
  void Attack(bool coordinator);

  fs::path dir_;
  std::string db_;
};

// The request targets that reach every handler with valid parameters.
std::vector<std::string> ValidTargets() {
  const std::string job = DashboardJobId(0, 0);
  return {"/",
          "/favicon.ico",
          "/assets/dashboard.js",
          "/assets/dashboard.css",
          "/api/info",
          "/api/live",
          "/api/sweeps",
          "/api/workers",
          "/api/sweep?name=mini",
          "/api/matrix?sweep=mini",
          "/api/curves?sweep=mini&experiment=CTRL&metric=cost&runs=all",
          "/api/curves?sweep=mini&experiment=RAND&metric=distance&iteration=1",
          "/api/figure.svg?sweep=mini&group=f1&kind=cost&policy=1&runs=all",
          "/api/figure.svg?sweep=mini&group=f2&kind=distance&iterations=1,3",
          "/api/figure.csv?sweep=mini&group=f1&kind=unstable",
          "/api/job?id=" + job + "&attempt=1",
          "/api/job?id=" + DashboardJobId(1, 1)};
}

// Bytes that must not break anything wherever they stand.
const std::vector<std::string>& BadPieces() {
  static const std::vector<std::string> pieces = {"%00",          "%ff",
                                                  "%00%ff",       "%c0%af",
                                                  "%c0%80",       "%e0%80%af",
                                                  "%ed%a0%80",    "%ed%bf%bf",
                                                  "%f4%90%80%80", "%f8%88%80%80%80",
                                                  "%fe%ff",       "%ef%bf%bf",
                                                  "%c2%85",       "%7f",
                                                  "%0d%0a",       "%0aX-Injected:%201",
                                                  "%22%3c%3e%26", "%",
                                                  "%g0",          "%2",
                                                  "%25",          "\xff",
                                                  "\xc3\xa9",     "%2e%2e%2f",
                                                  "%2F",          "..",
                                                  "%5c",          "%3f%23",
                                                  "%e2%80%ae",    "%u0000"};
  return pieces;
}

std::vector<Case> HostileCases_() {
  std::vector<Case> cases;
  const auto add = [&](const std::string& klass, const std::string& bytes, int status = 0) {
    Case c;
    c.klass = klass;
    c.bytes = bytes;
    c.status = status;
    cases.push_back(c);
  };
  // The request that ended both processes.
  add("regression /%00%ff", Request("/%00%ff"), 400);
  const std::vector<std::string> targets = ValidTargets();
  // Bad bytes in every path segment (replacing it, before and after it) and every query key and
  // value.
  for (const std::string& target : targets) {
    const std::size_t q = target.find('?');
    const std::string path = target.substr(0, q);
    const std::string query = q == std::string::npos ? "" : target.substr(q);
    std::vector<std::size_t> slashes;
    for (std::size_t i = 0; i < path.size(); ++i) {
      if (path[i] == '/') slashes.push_back(i);
    }
    for (const std::string& bad : BadPieces()) {
      for (std::size_t s : slashes) {
        const std::size_t next = path.find('/', s + 1);
        const std::string before = path.substr(0, s + 1);
        const std::string segment =
            path.substr(s + 1, next == std::string::npos ? std::string::npos : next - s - 1);
        const std::string after = next == std::string::npos ? "" : path.substr(next);
        add("bytes in path", Request(before + bad + after + query));
        add("bytes in path", Request(before + segment + bad + after + query));
      }
      if (query.empty()) {
        add("bytes in query", Request(path + "?" + bad + "=1"));
        add("bytes in query", Request(path + "?x=" + bad));
        continue;
      }
      // Each parameter: bad bytes in its key, after its value, as its value.
      std::vector<std::string> parts;
      std::stringstream in(query.substr(1));
      for (std::string part; std::getline(in, part, '&');) parts.push_back(part);
      for (std::size_t p = 0; p < parts.size(); ++p) {
        const std::size_t eq = parts[p].find('=');
        const std::string key = parts[p].substr(0, eq), value = parts[p].substr(eq + 1);
        for (const std::string& variant : {bad + key + "=" + value, key + bad + "=" + value,
                                           key + "=" + value + bad, key + "=" + bad}) {
          std::string rebuilt;
          for (std::size_t o = 0; o < parts.size(); ++o) {
            rebuilt += (o ? "&" : "") + (o == p ? variant : parts[o]);
          }
          add("bytes in query", Request(path + "?" + rebuilt));
        }
      }
    }
  }
  // Bad bytes in every header the dashboard reads and in others, raw and percent-encoded (a
  // server must not decode header values).
  for (const std::string& bad : BadPieces()) {
    for (const char* name : {"Host", "Authorization", "Cookie", "If-None-Match", "User-Agent",
                             "Accept", "Range", "X-Forwarded-For", "Content-Type"}) {
      const std::string value = std::string(name) == "Host" ? "127.0.0.1" + bad : "x" + bad + "y";
      const std::string headers =
          std::string(name) == "Host" ? "" : std::string(name) + ": " + value + "\r\n";
      if (std::string(name) == "Host") {
        add("bytes in headers",
            "GET /api/info HTTP/1.1\r\nHost: " + value + "\r\nConnection: close\r\n\r\n");
      } else {
        add("bytes in headers", Request("/api/info", headers));
        add("bytes in headers", Request("/api/matrix?sweep=mini", headers));
      }
    }
    add("bytes in headers", Request("/api/info", "X" + bad + ": 1\r\n"));
  }
  for (const char c : std::string("\x01\x7f\x0b\x0c\x1b", 5)) {
    add("bytes in headers", Request("/api/info", std::string("X-Ctl: a") + c + "b\r\n"));
  }
  add("bytes in headers", Request("/api/info", std::string("X-Nul: a\0b\r\n", 11)));
  add("bytes in headers", Request("/api/info", "X-Fold: a\r\n folded\r\n"));
  add("bytes in headers", Request("/api/info", "X-Cr: a\rb\r\n"));
  add("bytes in headers", Request("/api/info", "Bad Name: 1\r\n"));
  add("bytes in headers", Request("/api/info", ": empty name\r\n"));
  cases.back().tolerated =
      "the head ends at a line beginning with ':', the rest is refused as a request";
  add("bytes in headers", Request("/api/info", "NoColon\r\n"));
  add("bytes in headers", "GET /api/info HTTP/1.1\r\nConnection: close\r\n\r\n");  // no Host
  add("bytes in headers", Request("/api/info", "Host: 127.0.0.2\r\n"));            // two Hosts
  add("bytes in headers",
      Request("/api/info", "If-None-Match: \"" + std::string(200, 'f') + "\"\r\n"));
  // Every API number out of range or not a number.
  const std::vector<std::string> numbers = {"-1",
                                            "0",
                                            "-0",
                                            "1e308",
                                            "1e309",
                                            "-1e308",
                                            "9223372036854775807",
                                            "9223372036854775808",
                                            "-9223372036854775809",
                                            "18446744073709551616",
                                            "2147483648",
                                            "-2147483649",
                                            "4294967297",
                                            "NaN",
                                            "nan",
                                            "inf",
                                            "-inf",
                                            "Infinity",
                                            "0x10",
                                            "1.5",
                                            "1,",
                                            ",1",
                                            "1,,3",
                                            "%201",
                                            "1%20",
                                            "%091",
                                            "%2B1",
                                            "+1",
                                            "00000000000000000000001",
                                            std::string(200, '9'),
                                            "",
                                            "1%00",
                                            "1e-308",
                                            "0.0000001",
                                            "١",
                                            "%ef%bc%91"};
  const std::string job = DashboardJobId(0, 0);
  for (const std::string& n : numbers) {
    add("numbers",
        Request("/api/curves?sweep=mini&experiment=CTRL&metric=distance&iteration=" + n));
    add("numbers", Request("/api/job?id=" + job + "&attempt=" + n));
    add("numbers", Request("/api/figure.svg?sweep=mini&group=f2&kind=distance&iterations=" + n));
    add("numbers", Request("/api/figure.svg?sweep=mini&group=f2&kind=distance&iterations=1," + n));
    add("numbers", Request("/api/figure.svg?sweep=mini&group=f1&kind=cost&policy=" + n));
    add("numbers", Request("/api/job?id=" + n));
    add("numbers", Request("/api/sweep?name=" + n));
  }
  // Traversal: nothing outside the page's files, whatever the spelling.
  for (const std::string& t : std::vector<std::string>{"/assets/../../../../etc/passwd",
                                                       "/assets/..%2f..%2f..%2fetc%2fpasswd",
                                                       "/assets/%2e%2e/%2e%2e/etc/passwd",
                                                       "/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
                                                       "//etc/passwd",
                                                       "/assets//etc/passwd",
                                                       "/assets/..\\..\\etc\\passwd",
                                                       "/assets/%c0%ae%c0%ae/etc/passwd",
                                                       "/assets/....//....//etc/passwd",
                                                       "/api/../assets/dashboard.js",
                                                       "/./api/info",
                                                       "/api/./info",
                                                       "/assets/./dashboard.js",
                                                       "/assets/dashboard.js/..",
                                                       "/assets/.",
                                                       "/assets/",
                                                       "/assets",
                                                       "/api/",
                                                       "/api",
                                                       "/../../etc/passwd",
                                                       "/assets/%252e%252e/x",
                                                       "/assets/dashboard.js%00.png",
                                                       "/assets/.dashboard.js",
                                                       "/assets/dashboard.js;x",
                                                       "/assets/DASHBOARD.JS",
                                                       "/proc/self/environ",
                                                       "/api/info/../../etc/passwd"}) {
    add("traversal", Request(t));
  }
  // Huge and many headers, a huge target, odd request lines.
  add("size", Request("/api/info", "X-Big: " + std::string(8 * 1024, 'a') + "\r\n"));
  add("size", Request("/api/info", "X-Big: " + std::string(100 * 1024, 'a') + "\r\n"));
  add("size", Request("/api/info", "X-Big: " + std::string(1024 * 1024, 'a') + "\r\n"));
  {
    std::string many;
    for (int i = 0; i < 2000; ++i) many += "X-" + std::to_string(i) + ": v\r\n";
    add("size", Request("/api/info", many));
    std::string cookies;
    for (int i = 0; i < 3000; ++i) cookies += "c" + std::to_string(i) + "=v; ";
    add("size", Request("/api/info", "Cookie: " + cookies + "\r\n"));
    cases.back().tolerated = "a header line over 32 KB: the head of the 431 is sent twice";
  }
  add("size", Request("/api/matrix?sweep=" + std::string(3000, 'a')));
  add("size", Request("/" + std::string(100 * 1024, 'a')));
  add("size", Request("/api/info?" + std::string(50 * 1024, '&')));
  {
    std::string params;
    for (int i = 0; i < 500; ++i) params += "p" + std::to_string(i) + "=1&";
    add("size", Request("/api/matrix?" + params + "sweep=mini"));
    cases.back().tolerated = "more query parameters than 32 KB hold: closed after 5 s, unanswered";
  }
  for (
      const std::string& line : std::vector<std::string>{
          "GET /\r\n\r\n",
          "GET / HTTP/1.1\r\n\r\n",
          "GET / HTTP/2.0\r\nHost: 127.0.0.1\r\n\r\n",
          "GET / HTTP/9.9\r\nHost: 127.0.0.1\r\n\r\n",
          "GET / HTTP/1.10\r\nHost: 127.0.0.1\r\n\r\n",
          "get /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET  /api/info  HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET /api/info HTTP/1.1\nHost: 127.0.0.1\nConnection: close\n\n",
          "GET http://127.0.0.1/api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET http://evil.example/api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET * HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "OPTIONS * HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "CONNECT 127.0.0.1:22 HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "TRACE / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "BREW /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "G\xffT /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET /api/info HTTP/1.1 extra\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET /api/info#frag HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET /api/in\tfo HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "\r\n\r\nGET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
          "GET /api/info HTTP/1.0\r\n\r\n",
          std::string("GET /api/info\0 HTTP/1.1\r\n\r\n", 26),
          std::string(5000, 'G') + " / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"}) {
    add("request line", line);
    if (line.find('\0') != std::string::npos) {
      cases.back().tolerated = "a NUL in the request line: closed unanswered";
    }
  }
  // Bodies on GET and HEAD; request smuggling shapes. A body is never answered as a request.
  {
    const std::string inner = "GET /api/live HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
    const std::string last = Request("/api/sweeps");
    for (const std::string& framing :
         std::vector<std::string>{"Content-Length: " + std::to_string(inner.size()) + "\r\n",
                                  "Transfer-Encoding: chunked\r\n"}) {
      const bool chunked = framing.find("chunked") != std::string::npos;
      char size[16];
      std::snprintf(size, sizeof size, "%zx", inner.size());
      const std::string body =
          chunked ? std::string(size) + "\r\n" + inner + "\r\n0\r\n\r\n" : inner;
      for (const char* method : {"GET", "HEAD"}) {
        Case c;
        c.klass = "body on GET";
        c.bytes = Request("/api/info", framing, false, method) + body + last;
        c.expected = 2;
        c.head = {std::string(method) == "HEAD", false};
        c.must_contain = {"", "\"sweeps\""};
        cases.push_back(c);
      }
    }
    add("body on GET", Request("/api/info", "Content-Length: 1000000000000\r\n") + "abc");
    add("body on GET", Request("/api/info", "Content-Length: -5\r\n") + "abc");
    cases.back().tolerated = "a malformed Content-Length: the head of the 400 is sent twice";
    add("body on GET",
        Request("/api/info", "Content-Length: 5\r\nContent-Length: 7\r\n") + "abcdefg");
    add("body on GET",
        Request("/api/info", "Content-Length: 3\r\nTransfer-Encoding: chunked\r\n") + "0\r\n\r\n");
    add("body on GET", Request("/api/info", "Transfer-Encoding: gzip, chunked\r\n") + "0\r\n\r\n");
    add("body on GET",
        Request("/api/info", "Transfer-Encoding: chunked\r\n") + "ffffffffffffffffff\r\nabc\r\n");
    add("body on GET", Request("/api/info", "Content-Length: 2000\r\n") + std::string(2000, 'b'));
    add("body on GET",
        Request("/api/info", "Expect: 100-continue\r\nContent-Length: 10\r\n") + "0123456789");
    for (const char* method : {"POST", "PUT", "DELETE", "PATCH", "OPTIONS"}) {
      add("body on GET", Request("/api/sweeps", "Content-Length: 1\r\n", true, method) + "x");
    }
  }
  // Pipelined requests: all answered, in order.
  {
    const std::vector<std::pair<std::string, std::string>> sequence = {
        {"/api/info", "\"source\""},
        {"/api/live", "\"store_revision\""},
        {"/api/sweeps", "\"sweeps\""},
        {"/assets/dashboard.css", ""},
        {"/api/matrix?sweep=mini", "\"cells\""},
        {"/api/workers", "\"workers\""},
        {"/api/nothing", "no such endpoint"},
        {"/api/info", "\"source\""},
        {"/api/job?id=" + job, "\"job_id\""},
        {"/api/live", "\"store_revision\""}};
    for (int repeat = 0; repeat < 20; ++repeat) {
      Case c;
      c.klass = "pipelined";
      const int n = 2 + repeat % 9;
      for (int i = 0; i < n; ++i) {
        const bool head = (i + repeat) % 4 == 3;
        c.bytes += Request(sequence[static_cast<std::size_t>(i)].first, "", i == n - 1,
                           head ? "HEAD" : "GET");
        c.head.push_back(head);
        c.must_contain.push_back(head ? "" : sequence[static_cast<std::size_t>(i)].second);
      }
      c.expected = n;
      if (repeat % 3 == 1) c.split = 1;  // and split into single bytes
      cases.push_back(c);
    }
  }
  // Requests in single bytes.
  for (const std::string& target : ValidTargets()) {
    Case c;
    c.klass = "1-byte split";
    c.bytes = Request(target, "Accept: */*\r\n");
    c.split = 1;
    c.status = 200;
    cases.push_back(c);
  }
  // Range: ignored or one range, never an amplification.
  for (const std::string& range :
       std::vector<std::string>{"bytes=0-0" + std::string(",0-") + std::string(4000, '0'),
                                "bytes=0-,0-,0-,0-,0-,0-,0-,0-", "bytes=-1", "bytes=1-0",
                                "bytes=99999999999-", "bytes=0-18446744073709551616", "items=0-5",
                                "bytes=" + std::string(3000, ','), "bytes=0-1,2-3,4-5"}) {
    std::string amplified = "bytes=0-";
    for (int i = 0; i < 600; ++i) amplified += ",0-";
    for (const std::string& r : std::vector<std::string>{range, amplified}) {
      for (const char* target :
           {"/assets/dashboard.js", "/api/figure.svg?sweep=mini&group=f1&kind=cost"}) {
        add("range", Request(target, "Range: " + r + "\r\n"));
        cases.back().max_body = 1 << 20;  // the whole file is far less
      }
    }
  }
  return cases;
}

std::vector<Case> HostileHttp::HostileCases() { return HostileCases_(); }

// A normal client that asks for /api/info every 100 ms on fresh connections and records the
// longest wait and any failure.
class NormalClient {
 public:
  explicit NormalClient(std::function<int()> port) : port_(std::move(port)) {
    thread_ = std::thread([this] {
      while (!stop_) {
        const auto start = Clock::now();
        std::string failure;
        const int fd = Connect(port_());
        if (fd < 0) {
          failure = "cannot connect";
        } else {
          SendAll(fd, Request("/api/info"));
          bool closed = false;
          const std::string reply = ReadUntilClosed(fd, 30'000, nullptr, &closed);
          close(fd);
          std::size_t pos = 0;
          Response r;
          std::string why;
          if (ParseResponse(reply, &pos, false, &r, &why, true) != 1 || r.status != 200) {
            failure = "no 200 (" + gps::Excerpt(reply, 80) + ")";
          }
        }
        const double waited = Since(start);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          worst_s_ = std::max(worst_s_, waited);
          ++requests_;
          if (!failure.empty()) {
            ++failures_;
            last_failure_ = failure;
          }
          if (waited > kNormalBoundS) ++late_;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  ~NormalClient() { Stop(); }
  void Stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  // Forget what was seen so far (a phase starts).
  void Reset() {
    std::lock_guard<std::mutex> lock(mutex_);
    worst_s_ = 0;
    requests_ = failures_ = late_ = 0;
  }
  // Waits (at most 60 s) until the client has been answered at least once since Reset, so that
  // each phase's report covers at least one request.
  void AwaitOneRequest() {
    for (int waited = 0; waited < 600; ++waited) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (requests_ > 0) return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  double worst_s() {
    std::lock_guard<std::mutex> lock(mutex_);
    return worst_s_;
  }
  void Report(Tally& tally, const std::string& phase) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::printf("  normal client during %s: %d requests, %d failed, worst wait %.3f s\n",
                phase.c_str(), requests_, failures_, worst_s_);
    for (int i = 0; i < failures_; ++i) tally.Fail("normal client", phase + ": " + last_failure_);
    for (int i = 0; i < late_; ++i) {
      tally.Fail("normal client", phase + ": a wait over " + std::to_string(kNormalBoundS) + " s");
    }
  }

 private:
  std::function<int()> port_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::mutex mutex_;
  double worst_s_ = 0;
  int requests_ = 0, failures_ = 0, late_ = 0;
  std::string last_failure_;
};

void HostileHttp::Attack(bool coordinator) {
  const std::string db = (dir_ / (coordinator ? "coordinator.db" : "dashboard.db")).string();
  fs::copy_file(db_, db);
  Server server(coordinator, dir_, db);
  ASSERT_TRUE(server.Start()) << server.Log();
  Tally tally;
  NormalClient normal([&server] { return server.port(); });

  // 1. The single requests.
  const std::vector<Case> cases = HostileCases();
  const auto start = Clock::now();
  RunAll(server, cases, tally);
  std::printf("%s: %zu single cases in %.1f s\n", server.name().c_str(), cases.size(),
              Since(start));
  normal.Report(tally, "the hostile requests");

  // 2. Unterminated requests: an endless header and an endless body, four connections each, 16 MB
  // offered on each. The server stops reading (or answers and closes); its memory stays bounded.
  normal.Reset();
  const long rss_before_kb = server.RssKb();
  {
    std::vector<std::thread> floods;
    std::atomic<long long> accepted{0};
    for (int i = 0; i < 8; ++i) {
      floods.emplace_back([&, i] {
        tally.Count("unterminated");
        const int fd = Connect(server.port());
        if (fd < 0) return tally.Fail("unterminated", "cannot connect");
        const std::string start_bytes =
            i % 2 == 0 ? "GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Endless: "
                       : "GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: "
                         "100000000000\r\n\r\n";
        SendAll(fd, start_bytes);
        const std::string chunk(64 * 1024, i % 2 == 0 ? 'h' : 'b');
        long long sent = 0;
        while (sent < 16ll * 1024 * 1024 && SendAll(fd, chunk, 2000)) sent += chunk.size();
        accepted += sent;
        normal.AwaitOneRequest();  // the normal client is answered while the floods are open
        close(fd);
      });
    }
    for (std::thread& t : floods) t.join();
    const long grew_mb = (server.PeakRssKb() - rss_before_kb) / 1024;
    std::printf("  unterminated requests: %.1f MB taken by the server, peak RSS %ld MB (+%ld MB)\n",
                accepted.load() / 1048576.0, server.PeakRssKb() / 1024, grew_mb);
    if (grew_mb > 32) {
      tally.Fail("unterminated", "the server's memory grew by " + std::to_string(grew_mb) + " MB");
    }
  }
  if (server.DiedAndRestarted()) tally.Fail("crash", "unterminated requests");
  normal.Report(tally, "the unterminated requests");

  // 3. Slow clients beyond the stated limits: 64 connections that trickle a request header one
  // byte every 300 ms, for 9 s, and 8 that ask for a large reply and never read it. The server
  // closes the trickling ones (a request must arrive within 5 s), and the normal client is
  // answered throughout.
  normal.Reset();
  {
    std::vector<int> slow;
    for (int i = 0; i < 64; ++i) {
      const int fd = Connect(server.port());
      if (fd >= 0) slow.push_back(fd);
    }
    std::vector<int> readers;
    for (int i = 0; i < 8; ++i) {
      const int fd = Connect(server.port());
      if (fd < 0) continue;
      const int small = 4096;
      setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
      SendAll(fd, Request("/api/figure.svg?sweep=mini&group=f2&kind=distance", "", false) +
                      Request("/assets/dashboard.js", "", false));
      readers.push_back(fd);
    }
    const std::string trickle =
        "GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + std::string(200, 's');
    std::vector<bool> cut(slow.size(), false);
    const auto begin = Clock::now();
    for (std::size_t b = 0; Since(begin) < 9.0; ++b) {
      for (std::size_t i = 0; i < slow.size(); ++i) {
        if (cut[i]) continue;
        const char byte = trickle[b % trickle.size()];
        if (send(slow[i], &byte, 1, MSG_NOSIGNAL | MSG_DONTWAIT) != 1) cut[i] = true;
        pollfd p{slow[i], POLLIN, 0};
        if (!cut[i] && poll(&p, 1, 0) == 1) cut[i] = true;  // answered (a 408/400) or closed
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
    tally.Count("slow clients");
    const long still_open = std::count(cut.begin(), cut.end(), false);
    std::printf("  slow clients: %ld of %zu trickling connections still open after 9 s\n",
                still_open, slow.size());
    if (still_open > 0) {
      tally.Fail("slow clients", std::to_string(still_open) +
                                     " trickling connections kept open past the 5 s request limit");
    }
    for (int fd : slow) close(fd);
    for (int fd : readers) close(fd);
  }
  if (server.DiedAndRestarted()) tally.Fail("crash", "slow clients");
  normal.Report(tally, "the slow clients");
  normal.Stop();

  // 4. Still alive, still serving.
  tally.Count("alive at the end");
  if (!server.alive()) tally.Fail("alive at the end", "the process ended: " + server.Log());
  {
    Case c;
    c.klass = "alive at the end";
    c.bytes = Request("/api/info");
    c.status = 200;
    c.must_contain = {"\"source\""};
    Run(server, c, tally);
  }
  std::printf("%s", tally.Summary(server.name()).c_str());
  EXPECT_EQ(tally.total(), 0) << tally.Summary(server.name());
  server.Stop();
}

TEST_F(HostileHttp, TheDashboardCommandSurvivesAndAnswersEveryRequest) { Attack(false); }

TEST_F(HostileHttp, TheCoordinatorsDashboardSurvivesAndAnswersEveryRequest) { Attack(true); }

}  // namespace
