#include "site.h"

#include <arpa/inet.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "assets.h"
#include "gps/base/log.h"
#include "gps/base/text.h"

namespace gps::dashboard::internal {
namespace {

constexpr const char* kTokenCookie = "gpsfarm_token";

constexpr const char* kUnauthorizedPage =
    "<!DOCTYPE html><html lang=en><meta charset=utf-8><title>gpsfarm dashboard: token needed"
    "</title><body><h1>This dashboard needs its access token</h1>"
    "<p>Open the address with <code>?token=</code> and the token from the file given to "
    "<code>--token-file</code>, e.g. <code>http://HOST:PORT/?token=…</code>; the page then keeps "
    "it in a cookie. API clients send <code>Authorization: Bearer TOKEN</code>.</p></body></html>";

std::shared_ptr<spdlog::logger> Log() {
  static const std::shared_ptr<spdlog::logger> logger = ProcessLogger("dash");
  return logger;
}

// Thrown while a request is checked, answered with its status (a 4xx).
struct Refusal : std::runtime_error {
  Refusal(int code, const std::string& message, bool close_connection = false)
      : std::runtime_error(message), status(code), close(close_connection) {}
  int status;
  bool close;
};

// RFC 3986 characters of a request target (path and query): unreserved, sub-delims, ":", "@",
// "/", "?" and "%" (of an escape). Everything else — space, controls, bytes above 0x7e, and
// "#", "\", quotes, "<", ">", "[", "]", "{", "}", "|", "^", "`" — is refused before decoding.
bool TargetCharacter(unsigned char c) {
  if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9')) return true;
  return c != 0 && std::strchr("-._~!$&'()*+,;=:@/?%", c) != nullptr;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Printable UTF-8: well-formed, and no control character (C0 but `tab` if allowed, DEL, C1).
bool IsCleanText(std::string_view text, bool allow_tab) {
  if (!FindTextFault(text).ok()) return false;  // not UTF-8, NUL, C0/C1 controls but tab/LF/CR/NEL
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\n' || c == '\r' || (c == '\t' && !allow_tab)) return false;
    if (c == '\xc2' && i + 1 < text.size() && text[i + 1] == '\x85') return false;  // NEL
  }
  return true;
}

// Percent-decodes one path or query component (`plus_space`: "+" is a space, as forms send it)
// and checks the result is printable UTF-8; `what` names it in the refusal.
std::string Decode(std::string_view text, bool plus_space, const char* what) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '%') {
      const int hi = i + 2 < text.size() ? HexValue(text[i + 1]) : -1;
      const int lo = i + 2 < text.size() ? HexValue(text[i + 2]) : -1;
      if (hi < 0 || lo < 0) {
        throw Refusal(400, std::string("the request's ") + what +
                               " has a '%' that is not followed by two hexadecimal digits");
      }
      out += static_cast<char>(hi * 16 + lo);
      i += 2;
    } else {
      out += plus_space && text[i] == '+' ? ' ' : text[i];
    }
  }
  if (!IsCleanText(out, false)) {
    throw Refusal(400, std::string("the request's ") + what +
                           " is not printable UTF-8 once decoded: " + Excerpt(out, 60));
  }
  return out;
}

// The path and the query parameters of a request target, decoded and checked.
void ParseTarget(const std::string& target, std::string* path, Params* params) {
  if (target.size() > kMaxTargetLength) {
    throw Refusal(414, "request target longer than " + std::to_string(kMaxTargetLength) + " bytes",
                  true);
  }
  if (target.empty() || target.front() != '/') {
    throw Refusal(400, "the request target must be a path beginning with '/'");
  }
  for (const char c : target) {
    if (!TargetCharacter(static_cast<unsigned char>(c))) {
      throw Refusal(400, "the request target holds a character URLs do not allow (byte " +
                             Excerpt(std::string(1, c)) + "); percent-encode it");
    }
  }
  const std::size_t question = target.find('?');
  *path = Decode(std::string_view(target).substr(0, question), false, "path");
  params->clear();
  if (question == std::string::npos) return;
  const std::string_view query = std::string_view(target).substr(question + 1);
  std::size_t start = 0;
  while (start <= query.size()) {
    std::size_t end = query.find('&', start);
    if (end == std::string_view::npos) end = query.size();
    const std::string_view part = query.substr(start, end - start);
    if (!part.empty()) {
      const std::size_t equals = part.find('=');
      const std::string key = Decode(part.substr(0, equals), true, "query parameter name");
      const std::string value = equals == std::string_view::npos
                                    ? std::string()
                                    : Decode(part.substr(equals + 1), true, "query parameter");
      params->emplace(key, value);
    }
    start = end + 1;
  }
}

std::string LowerAscii(std::string text) {
  for (char& c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return text;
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

// Compares in time independent of where the strings differ (the token is a secret).
bool SameSecret(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ (i < b.size() ? b[i] : 0));
  }
  return diff == 0;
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

bool AssetName(const std::string& name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '.' || c == '-';
  });
}

// A 304 when the client holds these bytes already (the page polls; most answers repeat).
HttpAnswer WithEtag(std::string body, const std::string& type, const char* cache,
                    const std::string& if_none_match) {
  HttpAnswer a;
  const std::string etag = Etag(body);
  a.headers = {{"ETag", etag}, {"Cache-Control", cache}};
  if (if_none_match == etag) {
    a.status = 304;
    return a;
  }
  a.headers.emplace_back("Content-Type", type);
  a.body = std::move(body);
  return a;
}

}  // namespace

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  return false;
}

bool TokenCharacter(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
         c == '_' || c == '~' || c == '+' || c == '/' || c == '=' || c == '-';
}

const std::vector<std::pair<std::string, std::string>>& SecurityHeaders() {
  static const std::vector<std::pair<std::string, std::string>> headers = {
      {"X-Content-Type-Options", "nosniff"},
      {"X-Frame-Options", "DENY"},
      {"Referrer-Policy", "no-referrer"},
      // Everything comes from this server; no inline script, no frames, no forms.
      {"Content-Security-Policy",
       "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
       "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"},
  };
  return headers;
}

HttpAnswer ErrorAnswer(int status, const std::string& message, bool close) {
  HttpAnswer a;
  a.status = status;
  a.body = ErrorReply(status, message).body;
  a.headers = {{"Content-Type", "application/json"}, {"Cache-Control", "no-store"}};
  a.close = close;
  return a;
}

Site::Site(std::unique_ptr<Model> model, std::string token, std::string bound_host, bool insecure)
    : model_(std::move(model)),
      token_(std::move(token)),
      bound_host_(std::move(bound_host)),
      insecure_(insecure) {}

HttpAnswer Site::Respond(const HttpRequest& request) noexcept {
  try {
    try {
      return RespondOrThrow(request);
    } catch (const Refusal& r) {
      LogRefusal(request, r.what());
      return ErrorAnswer(r.status, r.what(), r.close);
    } catch (const std::exception& e) {
      Log()->error("request failed: {}", Excerpt(e.what(), 200));
      return ErrorAnswer(500, std::string("internal error: ") + e.what(), true);
    } catch (...) {
      return ErrorAnswer(500, "internal error", true);
    }
  } catch (...) {
    // Even building the error failed (memory): the smallest answer there is.
    HttpAnswer a;
    a.status = 500;
    a.close = true;
    return a;
  }
}

HttpAnswer Site::RespondOrThrow(const HttpRequest& request) {
  if (request.method != "GET" && request.method != "HEAD") {
    HttpAnswer a = ErrorAnswer(405, "the dashboard is read-only: GET and HEAD only", true);
    a.headers.emplace_back("Allow", "GET, HEAD");
    return a;
  }
  std::string path;
  Params params;
  ParseTarget(request.target, &path, &params);
  if (request.headers.size() > kMaxHeaders) {
    throw Refusal(431, "more than " + std::to_string(kMaxHeaders) + " header lines", true);
  }
  std::string host, authorization, cookie, if_none_match;
  bool has_host = false;
  for (const auto& [name, value] : request.headers) {
    if (value.size() > kMaxHeaderValue) {
      throw Refusal(431, "a header longer than " + std::to_string(kMaxHeaderValue) + " bytes",
                    true);
    }
    if (name.empty() || !std::all_of(name.begin(), name.end(), [](char c) {
          return TargetCharacter(static_cast<unsigned char>(c)) && c != '/' && c != '?' &&
                 c != '%' && c != '(' && c != ')' && c != ',' && c != ';' && c != '=' && c != ':' &&
                 c != '@';
        })) {
      throw Refusal(400, "a header name that is not a token: " + Excerpt(name), true);
    }
    if (!IsCleanText(value, true)) {
      throw Refusal(400, "header " + name + " is not printable UTF-8: " + Excerpt(value), true);
    }
    const std::string lower = LowerAscii(name);
    if (lower == "host") {
      if (has_host) throw Refusal(400, "two Host headers", true);
      has_host = true;
      host = value;
    } else if (lower == "authorization") {
      authorization = value;
    } else if (lower == "cookie") {
      cookie += (cookie.empty() ? "" : "; ") + value;
    } else if (lower == "if-none-match") {
      if_none_match = value;
    }
  }
  // DNS rebinding: a web page elsewhere could point a name at 127.0.0.1 and read the dashboard
  // through the browser; without a token only loopback names are accepted as Host.
  if (token_.empty() && !insecure_ && has_host) {
    const std::string name = HostOfHeader(host);
    if (!IsLoopbackHost(name) && name != bound_host_) {
      throw Refusal(403, "Host '" + name.substr(0, 100) + "' is not this loopback dashboard");
    }
  }
  if (!token_.empty()) {
    if (path == "/" && params.count("token") > 0) {
      if (params.count("token") > 1 || !SameSecret(params.find("token")->second, token_)) {
        LogRefusal(request, "wrong token in the query");
        HttpAnswer a;
        a.status = 401;
        a.headers = {{"Content-Type", "text/html; charset=utf-8"}};
        a.body = kUnauthorizedPage;
        return a;
      }
      // Keep the token in a cookie the page's requests carry, and drop it from the address bar.
      HttpAnswer a;
      a.status = 303;
      a.headers = {{"Set-Cookie", std::string(kTokenCookie) + "=" + token_ +
                                      "; Path=/; HttpOnly; SameSite=Strict"},
                   {"Location", "/"},
                   {"Content-Type", "text/plain; charset=utf-8"}};
      a.body = "See /";
      return a;
    }
    std::string given;
    if (authorization.compare(0, 7, "Bearer ") == 0) given = authorization.substr(7);
    if (given.empty()) given = CookieValue(cookie, kTokenCookie);
    if (given.empty() || !SameSecret(given, token_)) {
      LogRefusal(request, given.empty() ? "no token" : "wrong token");
      HttpAnswer a;
      a.status = 401;
      a.headers = {{"WWW-Authenticate", "Bearer realm=\"gpsfarm dashboard\""}};
      if (path.compare(0, 5, "/api/") == 0) {
        a.headers.emplace_back("Content-Type", "application/json");
        a.body = ErrorReply(401, "missing or wrong token").body;
      } else {
        a.headers.emplace_back("Content-Type", "text/html; charset=utf-8");
        a.body = kUnauthorizedPage;
      }
      return a;
    }
  }
  if (path == "/") {
    if (!params.empty()) {
      throw Refusal(400, "the page takes no query parameters (its views are after #)");
    }
    return Asset("index.html", if_none_match);
  }
  if (path == "/favicon.ico") return Asset("favicon.svg", if_none_match);
  if (path.compare(0, 8, "/assets/") == 0) {
    const std::string name = path.substr(8);
    if (!AssetName(name) || FindAsset(name) == nullptr) {
      return ErrorAnswer(404, "no such file: " + name.substr(0, 80));
    }
    return Asset(name, if_none_match);
  }
  if (path.compare(0, 5, "/api/") == 0) return Api(path, params, if_none_match);
  return ErrorAnswer(404, "no such page: " + path.substr(0, 100));
}

HttpAnswer Site::Asset(const std::string& name, const std::string& if_none_match) {
  const internal::Asset* asset = FindAsset(name);
  if (asset == nullptr) return ErrorAnswer(404, "no such file: " + name.substr(0, 80));
  return WithEtag(std::string(reinterpret_cast<const char*>(asset->data), asset->size),
                  asset->content_type, "no-cache", if_none_match);
}

HttpAnswer Site::Api(const std::string& path, const Params& params,
                     const std::string& if_none_match) {
  const auto start = std::chrono::steady_clock::now();
  Reply reply = model_->Handle(path, params);
  // The server's own time (browser developer tools and the benchmark read it).
  char timing[48];
  std::snprintf(
      timing, sizeof timing, "app;dur=%.2f",
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
  HttpAnswer a;
  if (reply.status != 200) {
    a.status = reply.status;
    a.headers = {{"Content-Type", reply.content_type}, {"Cache-Control", "no-store"}};
    a.body = std::move(reply.body);
  } else {
    a = WithEtag(std::move(reply.body), reply.content_type, "no-cache", if_none_match);
    if (!reply.download_name.empty()) {
      a.headers.emplace_back("Content-Disposition",
                             "attachment; filename=\"" + SafeFileName(reply.download_name) + "\"");
    }
  }
  a.headers.emplace_back("Server-Timing", timing);
  return a;
}

// Logs a refused request, at most one line every 10 s (a scanner must not flood the log).
void Site::LogRefusal(const HttpRequest& request, const std::string& why) {
  const std::int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                               std::chrono::steady_clock::now().time_since_epoch())
                               .count();
  std::int64_t last = last_refusal_log_ms_.load();
  if (now - last < 10'000 || !last_refusal_log_ms_.compare_exchange_strong(last, now)) return;
  Log()->warn("refused {} {} from {}: {} (further refusals for 10 s are not logged)",
              Excerpt(request.method, 10), Excerpt(request.target, 100), request.remote,
              Excerpt(why, 200));
}

}  // namespace gps::dashboard::internal
