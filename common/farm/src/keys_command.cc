// `gpsfarm keys`: a fresh CURVE key pair written as NAME.key / NAME.pub (curve.h).

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "gps/base/exit_codes.h"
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

void AddKeysCommand(CLI::App& app, int* exit_code) {
  static std::string out_dir, name;
  static bool force = false;
  out_dir.clear();  // the storage outlives one registration (tests register it more than once)
  name.clear();
  force = false;
  CLI::App* command =
      app.add_subcommand("keys", "Generate a CURVE key pair (NAME.key secret, NAME.pub public)");
  command->add_option("--out", out_dir, "Directory for the key files (created if needed)")
      ->required();
  command->add_option("--name", name, "File stem of the key pair (default: the host name)");
  command->add_flag("--force", force, "Replace existing key files");
  command->callback([exit_code] {
    const std::string stem = name.empty() ? HostName() : name;
    CurveKeyPair keys;
    try {
      keys = GenerateCurveKeyPair();
    } catch (const std::exception& e) {
      std::cerr << "gpsfarm keys: " << e.what() << '\n';
      *exit_code = kExitUsage;
      return;
    }
    if (const Status s = WriteKeyPair(out_dir, stem, keys, force); !s.ok()) {
      std::cerr << "gpsfarm keys: " << s.message() << '\n';
      *exit_code = kExitUsage;
      return;
    }
    const fs::path base = fs::path(out_dir) / stem;
    std::cout << "wrote " << base.string() << ".key (secret key, mode 0600: keep it private) and "
              << base.string() << ".pub (public key: give it to the coordinator's --allow list, "
              << "or to workers and clients as --server-key)\npublic key: " << keys.public_key
              << '\n';
    *exit_code = kExitOk;
  });
}

}  // namespace gps::farm
