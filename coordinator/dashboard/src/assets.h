#pragma once

// Private: the page's files (coordinator/dashboard/assets/), compiled into the binary by
// embed_assets.cmake so the dashboard reads no file at run time and needs no network.

#include <cstddef>
#include <string_view>

namespace gps::dashboard::internal {

struct Asset {
  const char* name;          ///< file name, e.g. "dashboard.js"
  const char* content_type;  ///< from the extension
  const unsigned char* data;
  std::size_t size;
};

/// Every asset (generated assets.cc).
extern const Asset kAssets[];
extern const std::size_t kAssetCount;

/// The asset called `name`, or nullptr.
inline const Asset* FindAsset(std::string_view name) {
  for (std::size_t i = 0; i < kAssetCount; ++i) {
    if (name == kAssets[i].name) return &kAssets[i];
  }
  return nullptr;
}

}  // namespace gps::dashboard::internal
