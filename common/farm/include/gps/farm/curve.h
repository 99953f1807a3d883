#pragma once

// CURVE keys of the farm (security by default), shared by the coordinator, the
// workers and the command-line clients. ZeroMQ stays in the .cc file: sockets are passed as the raw
// handles of zmq::socket_t::handle() / zmq::context_t::handle().
//
// Key files are Z85 text (ZeroMQ RFC 32), one key on its first line that is neither blank nor a
// '#' comment (a line whose first word is a valid key is a key, though '#' is a Z85 digit):
//   NAME.key  the secret key (mode 0600; loading refuses a file that group or others can read)
//   NAME.pub  the public key (one line, so `cat *.pub > allowed.txt` makes an allow-list file)
// An allow-list (`--allow`) is a directory (every `*.pub` in it; the key's name is the file stem)
// or a file with one key per line, optionally followed by a name ("KEY worker-3").

#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/status.h"

namespace gps::farm {

/// Length of a Z85-encoded 32-byte CURVE key.
inline constexpr int kZ85KeyLength = 40;

/// A CURVE key pair as Z85 text (kZ85KeyLength characters each).
struct CurveKeyPair {
  std::string public_key;
  std::string secret_key;
};

/// A fresh key pair (zmq_curve_keypair, libsodium's random generator).
/// @throws std::runtime_error if libzmq was built without CURVE.
CurveKeyPair GenerateCurveKeyPair();

/// True if `key` is kZ85KeyLength characters of valid Z85.
bool IsZ85Key(const std::string& key);

/// Writes `dir`/`name`.key (the secret, mode 0600) and `dir`/`name`.pub (the public key, 0644),
/// creating `dir` if needed. Refuses to replace existing files unless `overwrite`.
/// A failure names the file and the reason.
Status WriteKeyPair(const std::string& dir, const std::string& name, const CurveKeyPair& keys,
                    bool overwrite);

/// Reads a secret key file and derives its public key (zmq_curve_public). If a `.pub` file with
/// the same stem lies beside it, it must hold that public key. Refuses files readable by group or
/// others. A failure names the file and the reason.
Status LoadSecretKeyFile(const std::string& path, CurveKeyPair* out);

/// Reads a public key file (the first key line). A failure names the file and the reason.
Status LoadPublicKeyFile(const std::string& path, std::string* key);

/// One admitted peer: its public key and the name it is known by (the ZAP User-Id).
struct AllowedKey {
  std::string public_key;  ///< Z85
  std::string name;
};

/// Reads an allow-list: every `*.pub` in directory `path`, or the keys of list file `path`. A
/// list line without a name is named by its key. Refuses invalid keys and an empty list (a CURVE
/// server that admits nobody is a configuration error). A failure names the file and the reason.
Status LoadAllowList(const std::string& path, std::vector<AllowedKey>* out);

/// CURVE keys of a connecting peer (worker or client), Z85 text; all empty means plain TCP.
struct CurveClientKeys {
  std::string public_key;  ///< own public key
  std::string secret_key;  ///< own secret key
  std::string server_key;  ///< the coordinator's public key
  bool enabled() const { return !secret_key.empty(); }
};

/// Loads `--curve-secret` and `--server-key`: both or neither (neither gives disabled keys).
/// A failure names the file and the reason.
Status LoadCurveClientKeys(const std::string& secret_file, const std::string& server_key_file,
                           CurveClientKeys* out);

/// Makes `socket` (a zmq socket handle, before connect) a CURVE client with `keys`; nothing if
/// they are disabled. @throws std::runtime_error if libzmq refuses an option.
void ApplyCurveClient(void* socket, const CurveClientKeys& keys);

/// Watches one socket's handshakes through zmq_socket_monitor (an inproc PAIR socket), so that a
/// connecting peer can tell "the coordinator refused our key" (or "it uses CURVE and we do not")
/// from plain silence. Create it before the socket connects or binds; destroy it before the
/// socket's context. Not thread-safe (like sockets).
class HandshakeWatch {
 public:
  /// `context` and `socket` are raw zmq handles; the watch does not own them.
  HandshakeWatch(void* context, void* socket);
  ~HandshakeWatch();
  HandshakeWatch(const HandshakeWatch&) = delete;
  HandshakeWatch& operator=(const HandshakeWatch&) = delete;

  /// The monitor socket, to poll for ZMQ_POLLIN next to the watched socket.
  void* handle() const { return monitor_; }
  /// One failed handshake as libzmq reports it.
  struct Failure {
    int event = 0;         ///< ZMQ_EVENT_HANDSHAKE_FAILED_{NO_DETAIL,PROTOCOL,AUTH}
    int value = 0;         ///< errno, ZMQ_PROTOCOL_ERROR_* or the ZAP status code
    std::string endpoint;  ///< the socket's endpoint (the bound one on a server)
    bool refused_by_zap() const;
    /// What went wrong in words, without advice ("ZAP status 400", "ZMTP protocol error ...").
    std::string Detail() const;
  };
  /// Reads every pending event without blocking.
  std::vector<Failure> TakeFailures();
  /// TakeFailures, phrased for a connecting worker or client: a one-line description of the first
  /// failure (e.g. the coordinator's ZAP refusal, status 400) with what to check, or "".
  std::string TakeFailure();

 private:
  void* monitor_ = nullptr;
};

/// The options of `gpsfarm keys --out DIR [--name NAME] [--force]` (its command line: app/).
struct KeysOptions {
  std::string out_dir;  ///< --out: directory of the key files (created if needed)
  std::string name;     ///< --name: file stem; empty: the host name
  bool force = false;   ///< --force: replace existing key files
};

/// `gpsfarm keys`: writes a fresh key pair (WriteKeyPair) and prints the file names and the public
/// key on `out` (src/keys_command.cc). kInvalidArgument or WriteKeyPair's error (the line
/// "gpsfarm keys: <why>" also on `err`) if no pair could be made or written.
Status RunKeys(const KeysOptions& options, std::ostream& out, std::ostream& err);

}  // namespace gps::farm
