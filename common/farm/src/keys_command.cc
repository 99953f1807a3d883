// `gpsfarm keys`: a fresh CURVE key pair written as NAME.key / NAME.pub (curve.h).

#include <unistd.h>

#include <filesystem>
#include <ostream>

#include "gps/farm/curve.h"

namespace gps::farm {

namespace {

namespace fs = std::filesystem;

std::string HostName() {
  char host[256] = {};
  if (::gethostname(host, sizeof host - 1) != 0 || host[0] == '\0') return "gpsfarm";
  return host;
}

}  // namespace

Status RunKeys(const KeysOptions& options, std::ostream& out, std::ostream& err) {
  const std::string stem = options.name.empty() ? HostName() : options.name;
  CurveKeyPair keys;
  try {
    keys = GenerateCurveKeyPair();
  } catch (const std::exception& e) {
    err << "gpsfarm keys: " << e.what() << '\n';
    return Status::InvalidArgument(e.what());
  }
  if (const Status s = WriteKeyPair(options.out_dir, stem, keys, options.force); !s.ok()) {
    err << "gpsfarm keys: " << s.message() << '\n';
    return s;
  }
  const fs::path base = fs::path(options.out_dir) / stem;
  out << "wrote " << base.string() << ".key (secret key, mode 0600: keep it private) and "
      << base.string() << ".pub (public key: give it to the coordinator's --allow list, "
      << "or to workers and clients as --server-key)\npublic key: " << keys.public_key << '\n';
  return Status::Ok();
}

}  // namespace gps::farm
