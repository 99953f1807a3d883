#include "gps/farm/curve.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace gps::farm {

namespace {

namespace fs = std::filesystem;

// Splits a key file's text into its key lines' whitespace-separated words (blank and '#' comment
// lines skipped), each with its 1-based line number.
struct KeyLine {
  int line = 0;
  std::vector<std::string> words;
};
std::vector<KeyLine> KeyLines(const std::string& text) {
  std::vector<KeyLine> out;
  std::istringstream lines(text);
  int number = 0;
  for (std::string line; std::getline(lines, line);) {
    ++number;
    std::istringstream words(line);
    KeyLine key_line{number, {}};
    for (std::string word; words >> word;) key_line.words.push_back(word);
    if (key_line.words.empty()) continue;
    // '#' is also a Z85 digit: a line is a comment only if its first word is not a key.
    if (key_line.words.front().front() == '#' && !IsZ85Key(key_line.words.front())) continue;
    out.push_back(std::move(key_line));
  }
  return out;
}

Status ReadText(const std::string& path, std::string* text) {
  std::ifstream file(path, std::ios::binary);
  if (!file) {
    return Status::IoError("cannot read '" + path + "'");
  }
  std::ostringstream s;
  s << file.rdbuf();
  *text = s.str();
  return Status::Ok();
}

// The first key of a key file, validated.
Status ReadFirstKey(const std::string& path, std::string* key) {
  std::string text;
  if (Status s = ReadText(path, &text); !s.ok()) return s;
  const std::vector<KeyLine> lines = KeyLines(text);
  if (lines.empty()) {
    return Status::InvalidArgument("'" + path + "' holds no key");
  }
  if (!IsZ85Key(lines.front().words.front())) {
    return Status::InvalidArgument("'" + path + "' line " + std::to_string(lines.front().line) +
                                   ": not a " + std::to_string(kZ85KeyLength) +
                                   "-character Z85 CURVE key");
  }
  *key = lines.front().words.front();
  return Status::Ok();
}

// Writes `text` to `path` through a temporary file created with `mode` (so the secret is never
// readable by others, whatever the umask), then renames it into place.
Status WriteFileWithMode(const fs::path& path, const std::string& text, mode_t mode) {
  const fs::path tmp = path.string() + ".tmp";
  ::unlink(tmp.c_str());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
  if (fd < 0) {
    return Status::IoError("cannot create '" + tmp.string() + "': " + std::strerror(errno));
  }
  bool ok = ::fchmod(fd, mode) == 0;
  std::size_t written = 0;
  while (ok && written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    ok = n > 0;
    if (ok) written += static_cast<std::size_t>(n);
  }
  ok = ok && ::fsync(fd) == 0;
  const int saved_errno = errno;
  ok = ::close(fd) == 0 && ok;
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(ok ? errno : saved_errno);
    ::unlink(tmp.c_str());
    return Status::IoError("cannot write '" + path.string() + "': " + reason);
  }
  return Status::Ok();
}

// The name a `*.pub` file gives its keys: the file name without ".pub".
std::string StemOf(const fs::path& path) { return path.stem().string(); }

Status AddListFile(const fs::path& path, bool named_by_file, std::vector<AllowedKey>* out) {
  std::string text;
  if (Status s = ReadText(path.string(), &text); !s.ok()) return s;
  for (const KeyLine& line : KeyLines(text)) {
    const std::string& key = line.words.front();
    if (!IsZ85Key(key)) {
      return Status::InvalidArgument("allow-list '" + path.string() + "' line " +
                                     std::to_string(line.line) + ": '" + key + "' is not a " +
                                     std::to_string(kZ85KeyLength) + "-character Z85 CURVE key");
    }
    std::string name = line.words.size() > 1 ? line.words[1] : named_by_file ? StemOf(path) : key;
    out->push_back({key, std::move(name)});
  }
  return Status::Ok();
}

}  // namespace

CurveKeyPair GenerateCurveKeyPair() {
  char public_key[kZ85KeyLength + 1] = {};
  char secret_key[kZ85KeyLength + 1] = {};
  if (zmq_curve_keypair(public_key, secret_key) != 0) {
    throw std::runtime_error(std::string("zmq_curve_keypair failed (libzmq without CURVE?): ") +
                             zmq_strerror(zmq_errno()));
  }
  return {public_key, secret_key};
}

bool IsZ85Key(const std::string& key) {
  if (static_cast<int>(key.size()) != kZ85KeyLength) return false;
  std::uint8_t decoded[32];
  return zmq_z85_decode(decoded, key.c_str()) != nullptr;
}

Status WriteKeyPair(const std::string& dir, const std::string& name, const CurveKeyPair& keys,
                    bool overwrite) {
  if (name.empty() || name.front() == '.' || name.find('/') != std::string::npos) {
    return Status::InvalidArgument("key name '" + name +
                                   "': must be non-empty, without '/', not starting with '.'");
  }
  if (!IsZ85Key(keys.public_key) || !IsZ85Key(keys.secret_key)) {
    return Status::InvalidArgument("not a Z85 key pair");
  }
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) {
    return Status::IoError("cannot create directory '" + dir + "': " + error.message());
  }
  const fs::path secret_path = fs::path(dir) / (name + ".key");
  const fs::path public_path = fs::path(dir) / (name + ".pub");
  if (!overwrite) {
    for (const fs::path& p : {secret_path, public_path}) {
      if (fs::exists(p)) {
        return Status::InvalidArgument(
            "'" + p.string() +
            "' exists; pass --force to replace it (peers holding the old "
            "public key will be refused)");
      }
    }
  }
  if (Status s = WriteFileWithMode(secret_path, keys.secret_key + "\n", 0600); !s.ok()) return s;
  return WriteFileWithMode(public_path, keys.public_key + "\n", 0644);
}

Status LoadSecretKeyFile(const std::string& path, CurveKeyPair* out) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    return Status::IoError("cannot read secret key file '" + path + "': " + std::strerror(errno));
  }
  if ((st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return Status::InvalidArgument("secret key file '" + path +
                                   "' is accessible by group or others (mode " + mode +
                                   "): run chmod 600 '" + path + "'");
  }
  CurveKeyPair keys;
  if (Status s = ReadFirstKey(path, &keys.secret_key); !s.ok()) return s;
  char public_key[kZ85KeyLength + 1] = {};
  if (zmq_curve_public(public_key, keys.secret_key.c_str()) != 0) {
    return Status::IoError(std::string("zmq_curve_public failed (libzmq without CURVE?): ") +
                           zmq_strerror(zmq_errno()));
  }
  keys.public_key = public_key;
  fs::path beside(path);
  if (beside.extension() == ".key") {
    beside.replace_extension(".pub");
    std::string stored;
    if (fs::exists(beside)) {
      if (Status s = ReadFirstKey(beside.string(), &stored); !s.ok()) return s;
      if (stored != keys.public_key) {
        return Status::InvalidArgument("'" + beside.string() + "' is not the public key of '" +
                                       path + "'");
      }
    }
  }
  *out = std::move(keys);
  return Status::Ok();
}

Status LoadPublicKeyFile(const std::string& path, std::string* key) {
  return ReadFirstKey(path, key);
}

Status LoadAllowList(const std::string& path, std::vector<AllowedKey>* out) {
  std::vector<AllowedKey> keys;
  std::error_code error;
  if (fs::is_directory(path, error)) {
    std::vector<fs::path> files;
    for (const fs::directory_entry& entry : fs::directory_iterator(path, error)) {
      if (entry.path().extension() == ".pub" && entry.is_regular_file())
        files.push_back(entry.path());
    }
    if (error) {
      return Status::IoError("cannot list allow-list directory '" + path + "': " + error.message());
    }
    std::sort(files.begin(), files.end());  // a stable order for the log
    for (const fs::path& file : files) {
      if (Status s = AddListFile(file, /*named_by_file=*/true, &keys); !s.ok()) return s;
    }
  } else if (Status s = AddListFile(path, /*named_by_file=*/false, &keys); !s.ok()) {
    return s;
  }
  if (keys.empty()) {
    return Status::InvalidArgument("allow-list '" + path +
                                   "' holds no public key: it would admit nobody");
  }
  *out = std::move(keys);
  return Status::Ok();
}

Status LoadCurveClientKeys(const std::string& secret_file, const std::string& server_key_file,
                           CurveClientKeys* out) {
  *out = CurveClientKeys{};
  if (secret_file.empty() && server_key_file.empty()) return Status::Ok();
  if (secret_file.empty() || server_key_file.empty()) {
    return Status::InvalidArgument(
        "CURVE needs both --curve-secret (own key pair) and --server-key (the coordinator's "
        "public key)");
  }
  CurveKeyPair own;
  if (Status s = LoadSecretKeyFile(secret_file, &own); !s.ok()) return s;
  std::string server;
  if (Status s = LoadPublicKeyFile(server_key_file, &server); !s.ok()) return s;
  out->public_key = own.public_key;
  out->secret_key = own.secret_key;
  out->server_key = server;
  return Status::Ok();
}

void ApplyCurveClient(void* socket, const CurveClientKeys& keys) {
  if (!keys.enabled()) return;
  const auto set = [socket](int option, const std::string& value, const char* what) {
    if (zmq_setsockopt(socket, option, value.c_str(), value.size()) != 0) {
      throw std::runtime_error(std::string("cannot set ") + what + ": " +
                               zmq_strerror(zmq_errno()));
    }
  };
  set(ZMQ_CURVE_SERVERKEY, keys.server_key, "ZMQ_CURVE_SERVERKEY");
  set(ZMQ_CURVE_PUBLICKEY, keys.public_key, "ZMQ_CURVE_PUBLICKEY");
  set(ZMQ_CURVE_SECRETKEY, keys.secret_key, "ZMQ_CURVE_SECRETKEY");
}

HandshakeWatch::HandshakeWatch(void* context, void* socket) {
  static std::atomic<int> counter{0};
  const std::string address = "inproc://gpsfarm-handshake-watch-" + std::to_string(counter++);
  if (zmq_socket_monitor(socket, address.c_str(),
                         ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                             ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL |
                             ZMQ_EVENT_HANDSHAKE_FAILED_AUTH) != 0) {
    throw std::runtime_error(std::string("zmq_socket_monitor: ") + zmq_strerror(zmq_errno()));
  }
  monitor_ = zmq_socket(context, ZMQ_PAIR);
  const int linger = 0;
  if (monitor_ == nullptr || zmq_setsockopt(monitor_, ZMQ_LINGER, &linger, sizeof linger) != 0 ||
      zmq_connect(monitor_, address.c_str()) != 0) {
    const std::string error = zmq_strerror(zmq_errno());
    if (monitor_ != nullptr) zmq_close(monitor_);
    throw std::runtime_error("handshake monitor: " + error);
  }
}

HandshakeWatch::~HandshakeWatch() { zmq_close(monitor_); }

bool HandshakeWatch::Failure::refused_by_zap() const {
  return event == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH;
}

std::string HandshakeWatch::Failure::Detail() const {
  char hex[16];
  std::snprintf(hex, sizeof hex, "0x%08x", static_cast<unsigned>(value));
  switch (event) {
    case ZMQ_EVENT_HANDSHAKE_FAILED_AUTH: return "ZAP status " + std::to_string(value);
    case ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL:
      if (value == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH) return "security mechanism mismatch";
      if (value == ZMQ_PROTOCOL_ERROR_ZMTP_CRYPTOGRAPHIC) return "cryptographic error";
      return std::string("ZMTP protocol error ") + hex;
    default: return zmq_strerror(value);
  }
}

std::vector<HandshakeWatch::Failure> HandshakeWatch::TakeFailures() {
  std::vector<Failure> failures;
  while (true) {
    // An event is two frames: 16-bit event id + 32-bit value, then the endpoint.
    zmq_msg_t header;
    zmq_msg_init(&header);
    if (zmq_msg_recv(&header, monitor_, ZMQ_DONTWAIT) < 0) {
      zmq_msg_close(&header);
      return failures;
    }
    std::uint16_t event = 0;
    std::uint32_t value = 0;
    if (zmq_msg_size(&header) >= 6) {
      std::memcpy(&event, zmq_msg_data(&header), 2);
      std::memcpy(&value, static_cast<const char*>(zmq_msg_data(&header)) + 2, 4);
    }
    zmq_msg_close(&header);
    Failure failure;
    failure.event = event;
    failure.value = static_cast<int>(value);
    zmq_msg_t address;
    zmq_msg_init(&address);
    if (zmq_msg_recv(&address, monitor_, ZMQ_DONTWAIT) >= 0) {
      failure.endpoint.assign(static_cast<const char*>(zmq_msg_data(&address)),
                              zmq_msg_size(&address));
    }
    zmq_msg_close(&address);
    failures.push_back(std::move(failure));
  }
}

std::string HandshakeWatch::TakeFailure() {
  const std::vector<Failure> failures = TakeFailures();
  if (failures.empty()) return "";
  const Failure& f = failures.front();
  if (f.refused_by_zap()) {
    return "the coordinator at " + f.endpoint + " refused our CURVE key (" + f.Detail() +
           "): our public key is not on its --allow list";
  }
  if (f.event == ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL &&
      f.value == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH) {
    return "security handshake with " + f.endpoint + " failed (" + f.Detail() +
           "): a CURVE coordinator needs --curve-secret and --server-key, a plain one neither";
  }
  return "security handshake with " + f.endpoint + " failed (" + f.Detail() +
         "): do both sides use CURVE, and is --server-key the coordinator's public key?";
}

}  // namespace gps::farm
