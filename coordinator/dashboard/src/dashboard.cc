// The dashboard's HTTP server: libmicrohttpd (docs/dashboard.md "Security"), with its own threads
// polling with epoll, so that a slow or silent client holds a connection slot and a few kilobytes,
// never a thread. Every request is handed to the site (site.h) as received; nothing the server is
// sent reaches the model unchecked, and no exception crosses back into libmicrohttpd's C callbacks.

#include "gps/dashboard/dashboard.h"

#include <arpa/inet.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <strings.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <vector>

#include "gps/base/log.h"
#include "model.h"
#include "site.h"

namespace gps::dashboard {
namespace {

using Clock = std::chrono::steady_clock;

// The server's limits (docs/dashboard.md "Security"); the request's own are in site.h.
constexpr unsigned kThreads = 2;           // polling threads; the model answers one at a time
constexpr unsigned kMaxConnections = 256;  // open at once; beyond, new ones wait or are refused
constexpr std::size_t kConnectionMemory = 32 * 1024;  // per connection: request head and buffers
constexpr unsigned kIdleTimeoutS = 5;                 // a connection silent this long is closed
constexpr auto kRequestDeadline = std::chrono::seconds(5);  // to send a request's head
constexpr auto kReplyDeadline = std::chrono::seconds(30);   // to send the body and read the reply
constexpr auto kWatchPeriod = std::chrono::milliseconds(200);
constexpr std::size_t kMinTokenLength = 16;

std::shared_ptr<spdlog::logger> Log() {
  static const std::shared_ptr<spdlog::logger> logger = ProcessLogger("dash");
  return logger;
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
  if (t.size() < kMinTokenLength || !std::all_of(t.begin(), t.end(), internal::TokenCharacter)) {
    return Status::InvalidArgument(
        "--token-file " + path + ": the token must be one line of at least " +
        std::to_string(kMinTokenLength) +
        " characters from A-Z a-z 0-9 . _ ~ + / = - (e.g. made by: openssl rand -hex 24)");
  }
  *token = t;
  return Status::Ok();
}

// One connection as the deadline watch sees it.
struct Connection {
  int fd = -1;
  Clock::time_point since;    // when the current phase began
  bool awaiting_head = true;  // reading a request's head (else: its body, or our reply)
  bool cut = false;
};

// One request: its target as sent (from the URI callback, before any decoding), its body so far.
struct PendingRequest {
  std::string target;
  bool started = false;  // the handler has seen the head
  std::size_t body_bytes = 0;
};

MHD_Result Send(MHD_Connection* connection, const internal::HttpAnswer& answer) noexcept {
  MHD_Response* response = MHD_create_response_from_buffer(
      answer.body.size(), const_cast<char*>(answer.body.data()), MHD_RESPMEM_MUST_COPY);
  if (response == nullptr) return MHD_NO;  // out of memory: libmicrohttpd closes the connection
  for (const auto& [name, value] : internal::SecurityHeaders()) {
    MHD_add_response_header(response, name.c_str(), value.c_str());
  }
  for (const auto& [name, value] : answer.headers) {
    MHD_add_response_header(response, name.c_str(), value.c_str());
  }
  if (answer.close) MHD_add_response_header(response, MHD_HTTP_HEADER_CONNECTION, "close");
  const MHD_Result queued =
      MHD_queue_response(connection, static_cast<unsigned>(answer.status), response);
  MHD_destroy_response(response);
  return queued;
}

MHD_Result CollectHeader(void* cls, MHD_ValueKind, const char* key, size_t key_size,
                         const char* value, size_t value_size) noexcept {
  auto* request = static_cast<internal::HttpRequest*>(cls);
  try {
    request->headers.emplace_back(std::string(key != nullptr ? key : "", key_size),
                                  std::string(value != nullptr ? value : "", value_size));
  } catch (...) {
    return MHD_NO;
  }
  return MHD_YES;
}

std::string Remote(MHD_Connection* connection) {
  const MHD_ConnectionInfo* info =
      MHD_get_connection_info(connection, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
  if (info == nullptr || info->client_addr == nullptr) return "?";
  char text[INET6_ADDRSTRLEN] = "?";
  if (info->client_addr->sa_family == AF_INET) {
    inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(info->client_addr)->sin_addr, text,
              sizeof text);
  } else if (info->client_addr->sa_family == AF_INET6) {
    inet_ntop(AF_INET6, &reinterpret_cast<const sockaddr_in6*>(info->client_addr)->sin6_addr, text,
              sizeof text);
  }
  return text;
}

}  // namespace

bool HttpAddress::loopback() const { return internal::IsLoopbackHost(host); }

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
  std::unique_ptr<internal::Site> site;
  MHD_Daemon* daemon = nullptr;
  std::string url;
  std::atomic<bool> stopped{false};

  // The deadline watch. libmicrohttpd closes a connection only after kIdleTimeoutS of silence, so
  // a client trickling a byte a second would keep its connection for ever; the watch shuts down
  // the socket of any connection past its deadline, and libmicrohttpd then closes it as it would
  // any broken one. A connection is in `connections` from its start notification to its close
  // notification, which libmicrohttpd sends before it closes the socket: the descriptor the
  // watch shuts down is always still the connection's.
  std::mutex mutex;
  std::condition_variable wake;
  std::set<Connection*> connections;
  bool watching = true;
  std::thread watch;

  void Watch() {
    std::unique_lock<std::mutex> lock(mutex);
    while (watching) {
      wake.wait_for(lock, kWatchPeriod);
      const Clock::time_point now = Clock::now();
      for (Connection* c : connections) {
        if (c->cut || c->fd < 0) continue;
        if (now - c->since > (c->awaiting_head ? kRequestDeadline : kReplyDeadline)) {
          ::shutdown(c->fd, SHUT_RDWR);
          c->cut = true;
        }
      }
    }
  }

  static void OnConnection(void* cls, MHD_Connection* connection, void** socket_context,
                           MHD_ConnectionNotificationCode code) noexcept {
    Impl* self = static_cast<Impl*>(cls);
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
      auto* c = new (std::nothrow) Connection();
      if (c == nullptr) return;  // no memory: only libmicrohttpd's idle timeout holds for it
      const MHD_ConnectionInfo* info =
          MHD_get_connection_info(connection, MHD_CONNECTION_INFO_CONNECTION_FD);
      c->fd = info != nullptr ? info->connect_fd : -1;
      c->since = Clock::now();
      try {
        std::lock_guard<std::mutex> lock(self->mutex);
        self->connections.insert(c);
        *socket_context = c;
      } catch (...) {
        delete c;
      }
    } else if (code == MHD_CONNECTION_NOTIFY_CLOSED && *socket_context != nullptr) {
      auto* c = static_cast<Connection*>(*socket_context);
      {
        std::lock_guard<std::mutex> lock(self->mutex);
        self->connections.erase(c);
      }
      delete c;
      *socket_context = nullptr;
    }
  }

  // The connection's phase begins: reading a request's head (after a reply), or answering one.
  void Phase(MHD_Connection* connection, bool awaiting_head) {
    const MHD_ConnectionInfo* info =
        MHD_get_connection_info(connection, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
    if (info == nullptr || info->socket_context == nullptr) return;
    auto* c = static_cast<Connection*>(info->socket_context);
    std::lock_guard<std::mutex> lock(mutex);
    c->awaiting_head = awaiting_head;
    c->since = Clock::now();
  }

  // The request target exactly as sent (called once the request line is in); the request's state.
  static void* OnUri(void*, const char* uri, MHD_Connection*) noexcept {
    auto* request = new (std::nothrow) PendingRequest();
    if (request == nullptr) return nullptr;
    try {
      request->target = uri != nullptr ? uri : "";
    } catch (...) {
      delete request;
      return nullptr;
    }
    return request;
  }

  static void OnCompleted(void* cls, MHD_Connection* connection, void** request_context,
                          MHD_RequestTerminationCode) noexcept {
    delete static_cast<PendingRequest*>(*request_context);
    *request_context = nullptr;
    try {
      static_cast<Impl*>(cls)->Phase(connection, true);
    } catch (...) {
    }
  }

  MHD_Result Answer(MHD_Connection* connection, const char* method, PendingRequest* pending) {
    internal::HttpRequest request;
    request.method = method != nullptr ? method : "";
    request.target = pending->target;
    request.remote = Remote(connection);
    if (MHD_get_connection_values_n(connection, MHD_HEADER_KIND, &CollectHeader, &request) < 0) {
      return MHD_NO;
    }
    return Send(connection, site->Respond(request));
  }

  // libmicrohttpd's request callback: first with the head, then with pieces of the body, then once
  // more with none. A GET has no use for a body: one of at most kMaxBodyLength bytes is read and
  // dropped (so that the next request on the connection starts where it should), a longer one
  // gets 413 and the connection is closed.
  static MHD_Result OnRequest(void* cls, MHD_Connection* connection, const char*,
                              const char* method, const char*, const char*,
                              size_t* upload_data_size, void** request_context) noexcept {
    Impl* self = static_cast<Impl*>(cls);
    try {
      auto* pending = static_cast<PendingRequest*>(*request_context);
      if (pending == nullptr) {
        return Send(connection, internal::ErrorAnswer(400, "request not understood", true));
      }
      const std::string too_long = "a request body longer than " +
                                   std::to_string(internal::kMaxBodyLength) +
                                   " bytes (the dashboard answers GET and HEAD only)";
      if (!pending->started) {
        pending->started = true;
        self->Phase(connection, false);
        const char* length = MHD_lookup_connection_value(connection, MHD_HEADER_KIND,
                                                         MHD_HTTP_HEADER_CONTENT_LENGTH);
        // A body announced too long is refused before any of it is read (an answer queued now,
        // before the request is complete, makes libmicrohttpd close the connection after it).
        if (length != nullptr && (std::strlen(length) > 6 ||
                                  std::strtoul(length, nullptr, 10) > internal::kMaxBodyLength)) {
          return Send(connection, internal::ErrorAnswer(413, too_long, true));
        }
        // A body framed other than by one length or plain chunks is refused (libmicrohttpd would
        // wait for a body it cannot delimit; both at once is how requests are smuggled).
        const char* encoding = MHD_lookup_connection_value(connection, MHD_HEADER_KIND,
                                                           MHD_HTTP_HEADER_TRANSFER_ENCODING);
        if (encoding != nullptr && (length != nullptr || strcasecmp(encoding, "chunked") != 0)) {
          return Send(connection,
                      internal::ErrorAnswer(400,
                                            "a body framed by Transfer-Encoding other than "
                                            "'chunked' alone, or with Content-Length too",
                                            true));
        }
        // Otherwise the answer waits for the end of the request (body or none), as libmicrohttpd
        // wants for the connection to stay open for the next one.
        return MHD_YES;
      }
      if (*upload_data_size > 0) {
        pending->body_bytes += *upload_data_size;
        *upload_data_size = 0;
        if (pending->body_bytes > internal::kMaxBodyLength) {
          return Send(connection, internal::ErrorAnswer(413, too_long, true));
        }
        return MHD_YES;
      }
      return self->Answer(connection, method, pending);
    } catch (...) {
      return MHD_NO;  // libmicrohttpd closes the connection
    }
  }

  void StopServing() {
    if (daemon != nullptr) {
      MHD_stop_daemon(daemon);
      daemon = nullptr;
    }
    {
      std::lock_guard<std::mutex> lock(mutex);
      watching = false;
    }
    wake.notify_all();
    if (watch.joinable()) watch.join();
  }
};

Dashboard::Dashboard(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Dashboard::~Dashboard() { Stop(); }

const std::string& Dashboard::url() const { return impl_->url; }

void Dashboard::Stop() {
  if (impl_ == nullptr || impl_->stopped.exchange(true)) return;
  impl_->StopServing();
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
  std::unique_ptr<store::StoreReader> results;
  if (Status s = store::StoreReader::Open(options.db_path, &results); !s.ok()) {
    return s;
  }
  impl->site = std::make_unique<internal::Site>(
      std::make_unique<internal::Model>(std::move(results),
                                        std::filesystem::path(options.db_path).filename().string(),
                                        options.live, options.poll_ms),
      impl->token, impl->address.host, options.insecure);

  // The address to bind: IPv4, IPv6 or localhost (as 127.0.0.1).
  sockaddr_storage bind_address{};
  const bool v6 = impl->address.host.find(':') != std::string::npos;
  if (v6) {
    auto* a = reinterpret_cast<sockaddr_in6*>(&bind_address);
    a->sin6_family = AF_INET6;
    a->sin6_port = htons(static_cast<std::uint16_t>(impl->address.port));
    inet_pton(AF_INET6, impl->address.host.c_str(), &a->sin6_addr);
  } else {
    auto* a = reinterpret_cast<sockaddr_in*>(&bind_address);
    a->sin_family = AF_INET;
    a->sin_port = htons(static_cast<std::uint16_t>(impl->address.port));
    const std::string host = impl->address.host == "localhost" ? "127.0.0.1" : impl->address.host;
    inet_pton(AF_INET, host.c_str(), &a->sin_addr);
  }
  Impl* raw = impl.get();
  const unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | (v6 ? MHD_USE_IPv6 : 0);
  raw->daemon = MHD_start_daemon(
      flags, static_cast<std::uint16_t>(impl->address.port), nullptr, nullptr, &Impl::OnRequest,
      raw, MHD_OPTION_SOCK_ADDR, reinterpret_cast<const sockaddr*>(&bind_address),
      MHD_OPTION_THREAD_POOL_SIZE, kThreads, MHD_OPTION_CONNECTION_LIMIT, kMaxConnections,
      MHD_OPTION_CONNECTION_MEMORY_LIMIT, kConnectionMemory, MHD_OPTION_CONNECTION_TIMEOUT,
      kIdleTimeoutS, MHD_OPTION_STRICT_FOR_CLIENT, 0, MHD_OPTION_URI_LOG_CALLBACK, &Impl::OnUri,
      raw, MHD_OPTION_NOTIFY_COMPLETED, &Impl::OnCompleted, raw, MHD_OPTION_NOTIFY_CONNECTION,
      &Impl::OnConnection, raw, MHD_OPTION_END);
  if (raw->daemon == nullptr) {
    return Status::InvalidArgument("--http " + options.http +
                                   ": cannot listen there (address in use or not this machine's)");
  }
  const MHD_DaemonInfo* bound = MHD_get_daemon_info(raw->daemon, MHD_DAEMON_INFO_BIND_PORT);
  if (bound != nullptr && bound->port != 0) impl->address.port = bound->port;
  impl->url = "http://" + impl->address.ToString() + "/";
  impl->watch = std::thread([raw] { raw->Watch(); });
  if (!impl->address.loopback() && impl->token.empty()) {
    Log()->warn(
        "dashboard on {} without a token (--insecure): anyone who reaches the port can "
        "read the store",
        impl->address.ToString());
  }
  out->reset(new Dashboard(std::move(impl)));
  return Status::Ok();
}

}  // namespace gps::dashboard
