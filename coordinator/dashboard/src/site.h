#pragma once

// Private: what the dashboard answers to one HTTP request, without the server around it
// (docs/dashboard.md "Security"). The server (dashboard.cc, libmicrohttpd) hands over the request
// as received — method, the raw request target, the header lines, the body's length — and sends
// the answer. Everything a request must pass is checked here, before the model (model.h) sees it:
// the target's length and characters, its percent-decoding to UTF-8 without control characters,
// the headers' count, size and text, the method, the Host (DNS rebinding) and the token. The fuzz
// target (tests/fuzz/http_fuzz.cc) drives this class directly.

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "model.h"

namespace gps::dashboard::internal {

// Limits every request meets before it reaches a handler (docs/dashboard.md "Security").
inline constexpr std::size_t kMaxTargetLength = 2048;  // path + query string; longer gets 414
inline constexpr std::size_t kMaxBodyLength = 1024;    // GET has no body; a larger one gets 413
inline constexpr std::size_t kMaxHeaders = 64;         // more header lines get 431
inline constexpr std::size_t kMaxHeaderValue = 4096;   // a longer header value gets 431

struct HttpRequest {
  std::string method;
  std::string target;  ///< as sent: path and query, still percent-encoded
  std::vector<std::pair<std::string, std::string>> headers;  ///< as sent (names any case)
  std::string remote;                                        ///< the peer's address, for the log
};

struct HttpAnswer {
  int status = 200;
  std::vector<std::pair<std::string, std::string>> headers;  ///< beyond the security headers
  std::string body;
  bool close = false;  ///< close the connection after this answer
};

/// 127.0.0.0/8, ::1 or localhost.
bool IsLoopbackHost(const std::string& host);
/// The characters an access token may hold: A-Z a-z 0-9 . _ ~ + / = -
bool TokenCharacter(char c);

/// The security headers every answer carries.
const std::vector<std::pair<std::string, std::string>>& SecurityHeaders();

/// An answer with {"error": message} (JSON).
HttpAnswer ErrorAnswer(int status, const std::string& message, bool close = false);

class Site {
 public:
  /// `token` empty: none required. `bound_host`: the host the server listens on (a Host header
  /// naming it is accepted without a token). `insecure`: no Host check.
  Site(std::unique_ptr<Model> model, std::string token, std::string bound_host, bool insecure);

  /// The answer to `request`. Never throws: a failure inside becomes a 500 answer.
  HttpAnswer Respond(const HttpRequest& request) noexcept;

 private:
  HttpAnswer RespondOrThrow(const HttpRequest& request);
  HttpAnswer Asset(const std::string& name, const std::string& if_none_match);
  HttpAnswer Api(const std::string& path, const Params& params, const std::string& if_none_match);
  void LogRefusal(const HttpRequest& request, const std::string& why);

  std::unique_ptr<Model> model_;
  std::string token_;
  std::string bound_host_;
  bool insecure_;
  std::atomic<std::int64_t> last_refusal_log_ms_{0};
};

}  // namespace gps::dashboard::internal
