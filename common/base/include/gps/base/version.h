#pragma once

namespace gps {

/// The source version this binary was built from: `git describe --always --dirty` of the checkout
/// at build time (a commit hash, "-dirty" if there were uncommitted changes), or "unknown" without
/// git. Workers report it, the store keeps it per attempt, so every stored curve names its code.
const char* SoftwareVersion();

}  // namespace gps
