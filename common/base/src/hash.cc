#include "gps/base/hash.h"

#include <sodium.h>

#include "gps/base/check.h"

namespace gps {

std::string Blake2b128Hex(std::string_view bytes) {
  GPS_DEMAND(sodium_init() >= 0);
  unsigned char hash[16];
  crypto_generichash(hash, sizeof hash, reinterpret_cast<const unsigned char*>(bytes.data()),
                     bytes.size(), nullptr, 0);
  char hex[2 * sizeof hash + 1];
  sodium_bin2hex(hex, sizeof hex, hash, sizeof hash);
  return hex;
}

}  // namespace gps
