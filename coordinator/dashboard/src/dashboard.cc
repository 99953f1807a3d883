// The dashboard's HTTP side: address and token rules, the request limits, the security headers,
// the page and its assets from memory, and the API handed to the model (model.h).

#include "gps/dashboard/dashboard.h"

#include <arpa/inet.h>
#include <httplib.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "assets.h"
#include "gps/base/log.h"
#include "model.h"

namespace gps::dashboard {
namespace {

// Limits every request meets before it reaches a handler (docs/dashboard.md "Security").
constexpr std::size_t kMaxTargetLength = 2048;  // path + query string; longer gets 414
constexpr std::size_t kMaxBodyLength = 1024;    // GET has no body; anything larger gets 413
constexpr int kThreads = 8;                     // connections served at once
constexpr std::size_t kMaxWaiting = 32;         // accepted connections waiting for a thread
constexpr int kReadTimeoutS = 5;                // a request not sent within this gets 400 / closed
constexpr int kWriteTimeoutS = 5;               // a client not reading its reply is dropped
constexpr int kKeepAliveS = 3;                  // an idle connection is closed after this
constexpr std::size_t kMinTokenLength = 16;
constexpr const char* kTokenCookie = "gpsfarm_token";

std::shared_ptr<spdlog::logger> Log() {
  static const std::shared_ptr<spdlog::logger> logger = ProcessLogger("dash");
  return logger;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  return false;
}

// The host part of a Host header ("127.0.0.1:8080", "[::1]:8080", "localhost").
std::string HostOfHeader(const std::string& header) {
  if (!header.empty() && header.front() == '[') {
    const std::size_t close = header.find(']');
    return close == std::string::npos ? header : header.substr(1, close - 1);
  }
  const std::size_t colon = header.find(':');
  return colon == std::string::npos ? header : header.substr(0, colon);
}

bool TokenCharacter(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
         c == '_' || c == '~' || c == '+' || c == '/' || c == '=' || c == '-';
}

// Compares in time independent of where the strings differ (the token is a secret).
bool SameSecret(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ (i < b.size() ? b[i] : 0));
  }
  return diff == 0;
}

Status ReadToken(const std::string& path, std::string* token) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) {
    return Status::InvalidArgument("--token-file " + path + ": no such file");
  }
  if ((info.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(info.st_mode & 07777));
    return Status::InvalidArgument("--token-file " + path + " is readable by others (mode " + mode +
                                   "); make it private: chmod 600 " + path);
  }
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  std::string t = text.str();
  while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ')) t.pop_back();
  if (t.size() < kMinTokenLength || !std::all_of(t.begin(), t.end(), TokenCharacter)) {
    return Status::InvalidArgument(
        "--token-file " + path + ": the token must be one line of at least " +
        std::to_string(kMinTokenLength) +
        " characters from A-Z a-z 0-9 . _ ~ + / = - (e.g. made by: openssl rand -hex 24)");
  }
  *token = t;
  return Status::Ok();
}

std::string CookieValue(const std::string& header, const std::string& name) {
  std::size_t start = 0;
  while (start < header.size()) {
    std::size_t end = header.find(';', start);
    if (end == std::string::npos) end = header.size();
    std::string part = header.substr(start, end - start);
    while (!part.empty() && part.front() == ' ') part.erase(part.begin());
    if (part.compare(0, name.size() + 1, name + "=") == 0) return part.substr(name.size() + 1);
    start = end + 1;
  }
  return "";
}

// FNV-1a: an ETag needs to change with the bytes, not to resist attack.
std::string Etag(const std::string& body) {
  std::uint64_t hash = 1469598103934665603ull;
  for (unsigned char c : body) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  char text[24];
  std::snprintf(text, sizeof text, "\"%016llx\"", static_cast<unsigned long long>(hash));
  return text;
}

std::string SafeFileName(const std::string& name) {
  std::string out;
  for (char c : name) out += TokenCharacter(c) && c != '/' && c != '+' && c != '=' ? c : '_';
  return out;
}

// httplib's thread pool with a bounded queue. The accept loop hands every accepted connection to
// enqueue(); with an unbounded queue a flood of idle connections would use up the process's file
// descriptors, which inside a coordinator are also the farm's. When kMaxWaiting connections wait,
// enqueue() waits too: the accept loop pauses, further connections wait in (then overflow) the
// kernel's listen backlog, and what is open stays bounded.
class BoundedThreadPool final : public httplib::TaskQueue {
 public:
  explicit BoundedThreadPool(int threads) {
    for (int i = 0; i < threads; ++i) workers_.emplace_back([this] { Work(); });
  }
  ~BoundedThreadPool() override = default;

  void enqueue(std::function<void()> fn) override {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      space_.wait(lock, [this] { return jobs_.size() < kMaxWaiting || shutdown_; });
      if (!shutdown_) {
        jobs_.push_back(std::move(fn));
        ready_.notify_one();
        return;
      }
    }
    fn();  // stopping: serve (and close) it here rather than leak the connection
  }

  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      shutdown_ = true;
    }
    ready_.notify_all();
    space_.notify_all();
    for (std::thread& t : workers_) t.join();
  }

 private:
  void Work() {
    for (;;) {
      std::function<void()> fn;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        ready_.wait(lock, [this] { return !jobs_.empty() || shutdown_; });
        if (jobs_.empty()) return;  // shut down and drained
        fn = std::move(jobs_.front());
        jobs_.pop_front();
      }
      space_.notify_one();
      fn();
    }
  }

  std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<std::function<void()>> jobs_;
  bool shutdown_ = false;
  std::vector<std::thread> workers_;
};

constexpr const char* kUnauthorizedPage =
    "<!DOCTYPE html><html lang=en><meta charset=utf-8><title>gpsfarm dashboard: token needed"
    "</title><body><h1>This dashboard needs its access token</h1>"
    "<p>Open the address with <code>?token=</code> and the token from the file given to "
    "<code>--token-file</code>, e.g. <code>http://HOST:PORT/?token=…</code>; the page then keeps "
    "it in a cookie. API clients send <code>Authorization: Bearer TOKEN</code>.</p></body></html>";

}  // namespace

bool HttpAddress::loopback() const { return IsLoopbackHost(host); }

std::string HttpAddress::ToString() const {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

Status ParseHttpAddress(const std::string& text, HttpAddress* out) {
  const auto bad = [&](const std::string& why) {
    return Status::InvalidArgument("'" + text + "' is not an address HOST:PORT (" + why +
                                   "), e.g. 127.0.0.1:8080, [::1]:8080 or 127.0.0.1:0");
  };
  std::string host, port;
  if (!text.empty() && text.front() == '[') {
    const std::size_t close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      return bad("an IPv6 address needs brackets and a port");
    }
    host = text.substr(1, close - 1);
    port = text.substr(close + 2);
    in6_addr v6{};
    if (inet_pton(AF_INET6, host.c_str(), &v6) != 1) return bad("not an IPv6 address");
  } else {
    const std::size_t colon = text.rfind(':');
    if (colon == std::string::npos) return bad("no port");
    host = text.substr(0, colon);
    port = text.substr(colon + 1);
    in_addr v4{};
    if (host != "localhost" && inet_pton(AF_INET, host.c_str(), &v4) != 1) {
      return bad(host.find(':') != std::string::npos
                     ? "write an IPv6 address in brackets"
                     : "the host must be an IPv4 address or localhost");
    }
  }
  if (port.empty() || port.size() > 5 ||
      !std::all_of(port.begin(), port.end(), [](char c) { return c >= '0' && c <= '9'; }) ||
      std::stoi(port) > 65535) {
    return bad("the port must be a number 0-65535");
  }
  out->host = host;
  out->port = std::stoi(port);
  return Status::Ok();
}

struct Dashboard::Impl {
  DashboardOptions options;
  HttpAddress address;
  std::string token;  // empty: no token required
  std::unique_ptr<internal::Model> model;
  httplib::Server server;
  std::thread thread;
  std::string url;
  std::atomic<bool> stopped{false};
  std::atomic<std::int64_t> last_refusal_log_ms{0};

  // Logs a refused request, at most one line every 10 s (a scanner must not flood the log).
  void LogRefusal(const httplib::Request& req, const std::string& why) {
    const std::int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::steady_clock::now().time_since_epoch())
                                 .count();
    std::int64_t last = last_refusal_log_ms.load();
    if (now - last < 10'000 || !last_refusal_log_ms.compare_exchange_strong(last, now)) return;
    Log()->warn("refused {} {} from {}: {} (further refusals for 10 s are not logged)", req.method,
                req.path.substr(0, 100), req.remote_addr, why);
  }

  static void Refuse(httplib::Response& res, int status, const std::string& message,
                     bool close = false) {
    res.status = status;
    res.set_content(internal::ErrorReply(status, message).body, "application/json");
    if (close) res.set_header("Connection", "close");
  }

  // Everything a request must pass before any handler: size, method, Host, token.
  httplib::Server::HandlerResponse Admit(const httplib::Request& req, httplib::Response& res) {
    using Handled = httplib::Server::HandlerResponse;
    if (req.target.size() > kMaxTargetLength) {
      LogRefusal(req, "request target too long");
      Refuse(res, 414, "request target longer than " + std::to_string(kMaxTargetLength) + " bytes",
             true);
      return Handled::Handled;
    }
    if (req.method != "GET" && req.method != "HEAD") {
      Refuse(res, 405, "the dashboard is read-only: GET and HEAD only", true);
      res.set_header("Allow", "GET, HEAD");
      return Handled::Handled;
    }
    // DNS rebinding: a web page elsewhere could point a name at 127.0.0.1 and read the dashboard
    // through the browser; without a token only loopback names are accepted as Host.
    if (token.empty() && !options.insecure && req.has_header("Host")) {
      const std::string host = HostOfHeader(req.get_header_value("Host"));
      if (!IsLoopbackHost(host) && host != address.host) {
        LogRefusal(req, "Host '" + host + "' is not a loopback name");
        Refuse(res, 403, "Host '" + host.substr(0, 100) + "' is not this loopback dashboard");
        return Handled::Handled;
      }
    }
    if (!token.empty()) {
      if (req.path == "/" && req.has_param("token")) {
        if (!SameSecret(req.get_param_value("token"), token)) {
          LogRefusal(req, "wrong token in the query");
          res.status = 401;
          res.set_content(kUnauthorizedPage, "text/html; charset=utf-8");
          return Handled::Handled;
        }
        // Keep the token in a cookie the page's requests carry, and drop it from the address bar.
        res.set_header("Set-Cookie", std::string(kTokenCookie) + "=" + token +
                                         "; Path=/; HttpOnly; SameSite=Strict");
        res.set_redirect("/", 303);
        return Handled::Handled;
      }
      std::string given;
      const std::string authorization = req.get_header_value("Authorization");
      if (authorization.compare(0, 7, "Bearer ") == 0) given = authorization.substr(7);
      if (given.empty()) given = CookieValue(req.get_header_value("Cookie"), kTokenCookie);
      if (given.empty() || !SameSecret(given, token)) {
        LogRefusal(req, given.empty() ? "no token" : "wrong token");
        res.status = 401;
        res.set_header("WWW-Authenticate", "Bearer realm=\"gpsfarm dashboard\"");
        if (req.path.compare(0, 5, "/api/") == 0) {
          res.set_content(internal::ErrorReply(401, "missing or wrong token").body,
                          "application/json");
        } else {
          res.set_content(kUnauthorizedPage, "text/html; charset=utf-8");
        }
        return Handled::Handled;
      }
    }
    return Handled::Unhandled;
  }

  void ServeAsset(const httplib::Request& req, httplib::Response& res, const std::string& name) {
    const internal::Asset* asset = internal::FindAsset(name);
    if (asset == nullptr) {
      Refuse(res, 404, "no such file: " + name.substr(0, 80));
      return;
    }
    const std::string body(reinterpret_cast<const char*>(asset->data), asset->size);
    SendWithEtag(req, res, body, asset->content_type, "no-cache");
  }

  // A 304 when the client holds these bytes already (the page polls; most answers repeat).
  static void SendWithEtag(const httplib::Request& req, httplib::Response& res,
                           const std::string& body, const std::string& type, const char* cache) {
    const std::string etag = Etag(body);
    res.set_header("ETag", etag);
    res.set_header("Cache-Control", cache);
    if (req.get_header_value("If-None-Match") == etag) {
      res.status = 304;
      return;
    }
    res.set_content(body, type);
  }

  void ServeApi(const httplib::Request& req, httplib::Response& res) {
    const auto start = std::chrono::steady_clock::now();
    const internal::Reply reply = model->Handle(req.path, req.params);
    // The server's own time (browser developer tools and the benchmark read it).
    char timing[48];
    std::snprintf(
        timing, sizeof timing, "app;dur=%.2f",
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
            .count());
    res.set_header("Server-Timing", timing);
    if (reply.status != 200) {
      res.status = reply.status;
      res.set_header("Cache-Control", "no-store");
      res.set_content(reply.body, reply.content_type);
      return;
    }
    if (!reply.download_name.empty()) {
      res.set_header("Content-Disposition",
                     "attachment; filename=\"" + SafeFileName(reply.download_name) + "\"");
    }
    SendWithEtag(req, res, reply.body, reply.content_type, "no-cache");
  }

  void Routes() {
    server.new_task_queue = [] { return new BoundedThreadPool(kThreads); };
    server.set_read_timeout(kReadTimeoutS, 0);
    server.set_write_timeout(kWriteTimeoutS, 0);
    server.set_keep_alive_timeout(kKeepAliveS);
    server.set_keep_alive_max_count(100);
    server.set_payload_max_length(kMaxBodyLength);
    server.set_default_headers({
        {"X-Content-Type-Options", "nosniff"},
        {"X-Frame-Options", "DENY"},
        {"Referrer-Policy", "no-referrer"},
        // Everything comes from this server; no inline script, no frames, no forms.
        {"Content-Security-Policy",
         "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
         "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"},
    });
    server.set_pre_routing_handler(
        [this](const httplib::Request& req, httplib::Response& res) { return Admit(req, res); });
    server.Get("/", [this](const httplib::Request& req, httplib::Response& res) {
      if (!req.params.empty()) {
        Refuse(res, 400, "the page takes no query parameters (its views are after #)");
        return;
      }
      ServeAsset(req, res, "index.html");
    });
    server.Get("/favicon.ico", [this](const httplib::Request& req, httplib::Response& res) {
      ServeAsset(req, res, "favicon.svg");
    });
    server.Get(R"(/assets/([A-Za-z0-9_.-]+))",
               [this](const httplib::Request& req, httplib::Response& res) {
                 ServeAsset(req, res, req.matches[1]);
               });
    server.Get(R"(/api/.*)",
               [this](const httplib::Request& req, httplib::Response& res) { ServeApi(req, res); });
    // Unknown paths and other failures: a JSON (API) or plain message, never an empty reply.
    server.set_error_handler(httplib::Server::HandlerWithResponse([](const httplib::Request& req,
                                                                     httplib::Response& res) {
      if (!res.body.empty() || res.status == 304)
        return httplib::Server::HandlerResponse::Unhandled;
      const std::string message = res.status == 404 ? "no such page: " + req.path.substr(0, 100)
                                                    : "HTTP status " + std::to_string(res.status);
      res.set_content(internal::ErrorReply(res.status, message).body, "application/json");
      return httplib::Server::HandlerResponse::Handled;
    }));
    server.set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr error) {
          std::string what = "unknown error";
          try {
            std::rethrow_exception(error);
          } catch (const std::exception& e) {
            what = e.what();
          } catch (...) {
          }
          Refuse(res, 500, "internal error: " + what);
        });
  }
};

Dashboard::Dashboard(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Dashboard::~Dashboard() { Stop(); }

const std::string& Dashboard::url() const { return impl_->url; }

void Dashboard::Stop() {
  if (impl_ == nullptr || impl_->stopped.exchange(true)) return;
  impl_->server.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

Status Dashboard::Start(const DashboardOptions& options, std::unique_ptr<Dashboard>* out) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (Status s = ParseHttpAddress(options.http, &impl->address); !s.ok()) {
    return Status::InvalidArgument("--http: " + s.message());
  }
  if (options.poll_ms < 100 || options.poll_ms > 60'000) {
    return Status::InvalidArgument("the page's poll period must be 100-60000 ms");
  }
  if (!options.token_file.empty()) {
    if (Status s = ReadToken(options.token_file, &impl->token); !s.ok()) return s;
  }
  if (!impl->address.loopback() && impl->token.empty() && !options.insecure) {
    return Status::InvalidArgument(
        "--http " + options.http +
        " is not a loopback address: give --token-file FILE (every request must then carry the "
        "token) or --insecure (anyone who reaches the port reads the store), or keep the "
        "dashboard on 127.0.0.1 and reach it through an SSH tunnel (docs/dashboard.md)");
  }
  store::StoreOptions store_options;
  store_options.read_only = true;
  std::unique_ptr<store::ResultsStore> results;
  if (Status s = store::ResultsStore::Open(options.db_path, store_options, &results); !s.ok()) {
    return s;
  }
  impl->model = std::make_unique<internal::Model>(
      std::move(results), std::filesystem::path(options.db_path).filename().string(), options.live,
      options.poll_ms);
  impl->Routes();
  int port = impl->address.port;
  if (port == 0) {
    port = impl->server.bind_to_any_port(impl->address.host);
    if (port < 0) port = 0;
  } else if (!impl->server.bind_to_port(impl->address.host, port)) {
    port = 0;
  }
  if (port == 0) {
    return Status::InvalidArgument("--http " + options.http +
                                   ": cannot listen there (address in use or not this machine's)");
  }
  impl->address.port = port;
  impl->url = "http://" + impl->address.ToString() + "/";
  if (!impl->address.loopback() && impl->token.empty()) {
    Log()->warn(
        "dashboard on {} without a token (--insecure): anyone who reaches the port can "
        "read the store",
        impl->address.ToString());
  }
  Impl* raw = impl.get();
  impl->thread = std::thread([raw] { raw->server.listen_after_bind(); });
  // A stop() before the listening loop runs would be lost (the loop would then never end): return
  // only once it runs.
  for (int waited_ms = 0; !impl->server.is_running() && waited_ms < 10'000; ++waited_ms) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  out->reset(new Dashboard(std::move(impl)));
  return Status::Ok();
}

}  // namespace gps::dashboard
