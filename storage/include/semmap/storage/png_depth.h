// 16-bit single-channel PNG depth images (7-Scenes / TUM layout: uint16
// millimetres, 0 = no measurement), decoded with libpng: from a file (the
// dataset reader) or from bytes (what robots send to semmapd).
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "semmap/core/status.h"

namespace semmap::storage {

struct DepthPng {
  int width = 0;
  int height = 0;
  std::vector<std::uint16_t> millimetres;  // row-major
};

// Rejects, before allocating, images whose header claims a side longer than
// this (a PNG of a few bytes can claim gigapixels).
inline constexpr int kDefaultMaxPngSide = 8192;

struct ImageSize {
  int width = 0;   // pixels
  int height = 0;  // pixels
};

// Fails with INVALID_ARGUMENT naming `source` (a path or "frame 17: depth")
// for non-PNG, corrupt, truncated, too large, non-16-bit or non-grayscale
// data, and, when `expected` is given, for an image of another size (checked
// on the header, before any pixel is decoded). Interlaced images are read too.
StatusOr<DepthPng> decodeDepthPng(std::span<const std::uint8_t> bytes, const std::string& source,
                                  int max_side = kDefaultMaxPngSide, std::optional<ImageSize> expected = std::nullopt);

// Reads the file and decodes it; NOT_FOUND if it cannot be opened.
StatusOr<DepthPng> readDepthPng(const std::string& path);

}  // namespace semmap::storage
