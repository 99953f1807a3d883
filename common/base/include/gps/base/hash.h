#pragma once

// The project's one content hash: BLAKE2b (libsodium crypto_generichash) with a 16-byte digest, as
// 32 lower-case hex digits. Job ids (config::JobId), experiments.config_hash and sweeps.spec_hash
// in the store are all this function of their text, so it must never change.

#include <string>
#include <string_view>

namespace gps {

/// BLAKE2b-128 of `bytes`, 32 lower-case hex digits. Initialises libsodium if needed.
std::string Blake2b128Hex(std::string_view bytes);

}  // namespace gps
