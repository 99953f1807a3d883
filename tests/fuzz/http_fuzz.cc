// Fuzz target: the dashboard's HTTP surface (docs/dashboard.md "Security") over a real store
// (gps/testing/dashboard_store.h: worker names and failure reasons that are not UTF-8). Each input
// is a raw HTTP request, taken two ways:
//  - through the real server (gps::dashboard::Dashboard, libmicrohttpd) on loopback in this
//    process: the bytes are sent, the sending side is closed, and whatever comes back must be a
//    sequence of HTTP responses with status 2xx-4xx (or 500 from a handler that failed — a
//    finding nonetheless, see below);
//  - split by this target's own parser (request line, header lines) and handed to the request
//    handling behind the server (internal::Site::Respond) directly, which reaches every check
//    without the server's own refusals in front.
// Properties beyond "no crash, leak or undefined behaviour": every answer has a status of 2xx-4xx,
// header values without CR or LF, a body that is UTF-8 for text and parses for JSON.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "gps/base/text.h"
#include "gps/dashboard/dashboard.h"
#include "gps/store/reader.h"
#include "gps/testing/dashboard_store.h"
#include "model.h"
#include "site.h"

namespace {

namespace fs = std::filesystem;
using gps::dashboard::internal::HttpAnswer;
using gps::dashboard::internal::HttpRequest;

[[noreturn]] void Fail(const std::string& why, const std::string& detail) {
  std::fprintf(stderr, "http_fuzz: %s: %s\n", why.c_str(), gps::Excerpt(detail, 300).c_str());
  std::abort();
}

bool TextType(const std::string& type) {
  return type.find("json") != std::string::npos || type.find("text") != std::string::npos ||
         type.find("svg") != std::string::npos || type.find("javascript") != std::string::npos;
}

void CheckBody(int status, const std::string& type, const std::string& body) {
  if (status < 200 || status >= 500) Fail("status " + std::to_string(status), body);
  if (TextType(type) && !gps::IsUtf8(body)) Fail("a " + type + " body that is not UTF-8", body);
  if (type.find("application/json") != std::string::npos &&
      nlohmann::json::parse(body, nullptr, false).is_discarded()) {
    Fail("a JSON body that does not parse", body);
  }
}

class Harness {
 public:
  Harness() {
    static const fs::path dir =
        fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    db_ = dir / ("gps_http_fuzz_" + std::to_string(getpid()) + ".db");
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_.string() + suffix);
    if (!gps::testing::WriteDashboardStore(db_.string()).ok()) std::abort();
    std::unique_ptr<gps::store::StoreReader> store;
    if (!gps::store::StoreReader::Open(db_.string(), &store).ok()) std::abort();
    site_ = std::make_unique<gps::dashboard::internal::Site>(
        std::make_unique<gps::dashboard::internal::Model>(std::move(store), "fuzz.db", nullptr,
                                                          1000),
        "", "127.0.0.1", false);
    gps::dashboard::DashboardOptions dashboard_options;
    dashboard_options.db_path = db_.string();
    dashboard_options.http = "127.0.0.1:0";
    if (!gps::dashboard::Dashboard::Start(dashboard_options, &server_).ok()) std::abort();
    port_ = std::stoi(server_->url().substr(server_->url().rfind(':') + 1));
  }
  ~Harness() {
    server_.reset();
    site_.reset();
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_.string() + suffix);
  }

  // The request as this target's parser splits it, to Site::Respond.
  void Direct(std::string_view bytes) {
    HttpRequest request;
    const std::size_t line_end = bytes.find("\r\n");
    if (line_end == std::string_view::npos) return;
    const std::string_view line = bytes.substr(0, line_end);
    const std::size_t space1 = line.find(' ');
    const std::size_t space2 = line.rfind(' ');
    if (space1 == std::string_view::npos || space2 <= space1) return;
    request.method = std::string(line.substr(0, space1));
    request.target = std::string(line.substr(space1 + 1, space2 - space1 - 1));
    std::size_t at = line_end + 2;
    while (at < bytes.size()) {
      std::size_t end = bytes.find("\r\n", at);
      if (end == std::string_view::npos) end = bytes.size();
      const std::string_view header = bytes.substr(at, end - at);
      at = end + 2;
      if (header.empty()) break;
      const std::size_t colon = header.find(':');
      if (colon == std::string_view::npos) continue;
      std::string_view value = header.substr(colon + 1);
      while (!value.empty() && (value.front() == ' ' || value.front() == '\t')) {
        value.remove_prefix(1);
      }
      request.headers.emplace_back(std::string(header.substr(0, colon)), std::string(value));
    }
    const HttpAnswer answer = site_->Respond(request);
    std::string type;
    for (const auto& [name, value] : answer.headers) {
      if (name.find_first_of("\r\n") != std::string::npos ||
          value.find_first_of("\r\n") != std::string::npos || !gps::IsUtf8(value)) {
        Fail("a header that would split the response", name + ": " + value);
      }
      if (name == "Content-Type") type = value;
    }
    if (answer.status == 304) return;
    CheckBody(answer.status, type, answer.body);
  }

  // The raw bytes to the real server; every reply must be HTTP.
  void Served(std::string_view bytes) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<std::uint16_t>(port_));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
      Fail("cannot connect to the server", "");
    }
    std::size_t sent = 0;
    while (sent < bytes.size()) {
      const ssize_t n = send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) break;  // the server closed (it answered and gave up on the rest)
      sent += static_cast<std::size_t>(n);
    }
    shutdown(fd, SHUT_WR);
    // What comes back until the server closes, or until it has been silent for 20 ms (a request
    // the bytes do not complete waits for more; the server's own deadline is 5 s, too long here).
    std::string reply;
    char buffer[16384];
    bool closed = false;
    for (;;) {
      pollfd p{fd, POLLIN, 0};
      if (poll(&p, 1, 20) != 1) break;
      const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
      if (n <= 0) {
        closed = true;
        break;
      }
      reply.append(buffer, static_cast<std::size_t>(n));
    }
    close(fd);
    CheckReplies(reply, bytes, closed);
  }

 private:
  // `complete`: the server closed (else the last reply may be cut short by the wait above).
  static void CheckReplies(const std::string& reply, std::string_view request, bool complete) {
    std::size_t at = 0;
    while (at < reply.size()) {
      const std::size_t head_end = reply.find("\r\n\r\n", at);
      if (head_end == std::string::npos)
        Fail("a reply without the end of its head", reply.substr(at));
      const std::string head = reply.substr(at, head_end - at);
      if (head.compare(0, 9, "HTTP/1.1 ") != 0 && head.compare(0, 9, "HTTP/1.0 ") != 0) {
        Fail("a reply that is not HTTP", head);
      }
      const int status = std::atoi(head.c_str() + 9);
      std::string type;
      std::size_t length = 0;
      bool has_length = false;
      std::size_t line = head.find("\r\n");
      while (line != std::string::npos) {
        const std::size_t next = head.find("\r\n", line + 2);
        const std::string header =
            head.substr(line + 2, next == std::string::npos ? std::string::npos : next - line - 2);
        const std::size_t colon = header.find(':');
        std::string name = header.substr(0, colon);
        for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        const std::string value = colon == std::string::npos ? "" : header.substr(colon + 2);
        if (name == "content-type") type = value;
        if (name == "content-length") {
          length = std::strtoul(value.c_str(), nullptr, 10);
          has_length = true;
        }
        line = next;
      }
      at = head_end + 4;
      if (status / 100 == 1) continue;
      // A reply to HEAD has a length but no body; the request's method tells.
      const bool head_request =
          request.substr(0, 5) == "HEAD " || request.find("\nHEAD ") != std::string_view::npos;
      if (status == 304 || status == 204 || head_request) {
        if (status < 200 || status >= 600) Fail("status " + std::to_string(status), head);
        if (head_request && status != 304) break;  // bodies of HEAD replies cannot be told apart
        continue;
      }
      if (!has_length) Fail("a reply without Content-Length", head);
      if (at + length > reply.size()) {
        if (!complete) return;
        Fail("a reply shorter than its Content-Length", head);
      }
      const std::string body = reply.substr(at, length);
      // libmicrohttpd 0.9.75 sends the head of some of its own refusals twice (a malformed
      // Content-Length, a header line over its memory limit) and then closes (docs/dashboard.md
      // "Security"): what follows is its own error page, nothing of ours.
      if ((status == 400 || status == 431) && body.compare(0, 7, "HTTP/1.") == 0) return;
      at += length;
      if (status == 505) continue;  // libmicrohttpd's refusal of a version it does not speak
      if (type.empty()) {
        if (status < 200 || status >= 500) Fail("status " + std::to_string(status), head);
        continue;  // libmicrohttpd's own refusals (400, 413, 414, 431) carry a short HTML body
      }
      CheckBody(status, type, body);
    }
  }

  fs::path db_;
  std::unique_ptr<gps::dashboard::internal::Site> site_;
  std::unique_ptr<gps::dashboard::Dashboard> server_;
  int port_ = 0;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Harness* harness = new Harness();  // lives for the process (its server threads too)
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  harness->Direct(bytes);
  // Only a complete request head is worth the server's time (the rest only waits for more).
  if (bytes.find("\r\n\r\n") != std::string_view::npos ||
      bytes.find("\n\n") != std::string_view::npos) {
    harness->Served(bytes);
  }
  return 0;
}
