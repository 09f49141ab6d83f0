// decodeDepthPng() on PNGs written here with libpng: interlaced ones, and
// headers whose size disagrees with what the caller expects. (Real frames:
// tests/unit/clients/test_dataset.cpp.)
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <png.h>
#include <zlib.h>

#include <cstdint>
#include <vector>

#include "semmap/storage/png_depth.h"

namespace semmap::storage {
namespace {

using ::testing::HasSubstr;

void appendBytes(png_structp png, png_bytep data, png_size_t length) {
  auto* out = static_cast<std::vector<std::uint8_t>*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + length);
}

// A 16-bit greyscale PNG of `samples` (row-major), Adam7-interlaced or not.
std::vector<std::uint8_t> writePng(int width, int height, const std::vector<std::uint16_t>& samples, bool adam7) {
  std::vector<std::uint8_t> out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    ADD_FAILURE() << "libpng could not write the test image";
    return {};
  }
  png_set_write_fn(png, &out, appendBytes, nullptr);
  png_set_IHDR(png, info, width, height, 16, PNG_COLOR_TYPE_GRAY,
               adam7 ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_swap(png);  // our samples are little-endian, PNG's big-endian
  std::vector<std::uint16_t> copy = samples;
  std::vector<png_bytep> rows(static_cast<std::size_t>(height));
  for (int y = 0; y < height; ++y) rows[y] = reinterpret_cast<png_bytep>(copy.data() + y * width);
  png_write_image(png, rows.data());  // every Adam7 pass when interlaced
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return out;
}

// Distinct values everywhere, so that a pixel from the wrong place shows.
std::vector<std::uint16_t> ramp(int width, int height) {
  std::vector<std::uint16_t> samples;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) samples.push_back(static_cast<std::uint16_t>(1000 + 100 * v + u));
  }
  return samples;
}

TEST(DecodeDepthPng, ReadsInterlacedImagesLikePlainOnes) {
  // Found by tests/fuzz (png_depth): Adam7 images were read as if they were
  // not interlaced, giving scrambled depth; an odd size exercises partial
  // passes.
  const int width = 13, height = 7;
  const std::vector<std::uint16_t> samples = ramp(width, height);
  for (bool adam7 : {false, true}) {
    auto decoded = decodeDepthPng(writePng(width, height, samples, adam7), "depth.png");
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->width, width);
    EXPECT_EQ(decoded->height, height);
    EXPECT_EQ(decoded->millimetres, samples) << (adam7 ? "Adam7" : "not interlaced");
  }
}

TEST(DecodeDepthPng, RefusesAnotherSizeThanExpectedFromTheHeaderAlone) {
  const std::vector<std::uint8_t> png = writePng(16, 12, ramp(16, 12), false);
  auto fits = decodeDepthPng(png, "frame 3: depth.png_uint16_mm", kDefaultMaxPngSide, ImageSize{16, 12});
  ASSERT_TRUE(fits.ok()) << fits.status();

  auto other = decodeDepthPng(png, "frame 3: depth.png_uint16_mm", kDefaultMaxPngSide, ImageSize{8, 6});
  EXPECT_EQ(other.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(other.status().message(), HasSubstr("frame 3: depth.png_uint16_mm is 16x12 but intrinsics say 8x6"));

  // A header claiming 4096x4096 over the data of 16x12 pixels: refused for
  // its size, before allocating the 32 MB it claims and decoding until the
  // data runs out.
  std::vector<std::uint8_t> huge = png;
  huge[16] = 0, huge[17] = 0, huge[18] = 0x10, huge[19] = 0;  // width 4096
  huge[20] = 0, huge[21] = 0, huge[22] = 0x10, huge[23] = 0;  // height 4096
  const std::uint32_t crc = static_cast<std::uint32_t>(crc32(crc32(0, huge.data() + 12, 4), huge.data() + 16, 13));
  for (int i = 0; i < 4; ++i) huge[29 + i] = static_cast<std::uint8_t>(crc >> (24 - 8 * i));
  auto claimed = decodeDepthPng(huge, "frame 4: depth.png_uint16_mm", 4096, ImageSize{640, 480});
  EXPECT_THAT(claimed.status().message(), HasSubstr("is 4096x4096 but intrinsics say 640x480"));
}

TEST(DecodeDepthPng, RefusesChunksLongerThanTheDataBeforeLibpngAllocatesThem) {
  // Found by tests/fuzz (png_depth): these 100 bytes (an 80x60 header, then
  // a tEXt chunk claiming 1090519065 bytes) made libpng allocate and clear
  // 1 GB, for about 20 s, before noticing that the data had ended.
  const std::string input(
      "\x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x50\x00\x00\x00\x3c"
      "\x10\x00\x00\x00\x00\x84\xdc\xbe\x13\x00\x00\x00\x04\x67\x41\x4d\x41\x00\x01\x86\xa0\x32\xe8\x96"
      "\x5f\x00\x00\x00\x01\x74\x42\x49\x54\x0d\x96\xa3\xaf\x16\x41\x00\x00\x19\x74\x45\x58\x74\x53\x6f"
      "\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x00\x84\xdc\xbe\x13\x00\x00\x00\x04\x67\x41\x4d"
      "\x41\x00\x01\x47",
      100);
  const std::vector<std::uint8_t> bytes(input.begin(), input.end());
  auto decoded = decodeDepthPng(bytes, "frame 6: depth");
  EXPECT_EQ(decoded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(decoded.status().message(),
              HasSubstr("frame 6: depth: corrupt or truncated PNG data (the chunk at byte 62 claims "
                        "1090519065 bytes, more than the 26 that follow)"));
}

TEST(DecodeDepthPng, TruncatedOrCorruptInterlacedDataIsAnError) {
  const std::vector<std::uint8_t> png = writePng(16, 12, ramp(16, 12), true);
  std::vector<std::uint8_t> truncated(png.begin(), png.end() - 20);  // cut into the image data
  EXPECT_THAT(decodeDepthPng(truncated, "frame 5: depth").status().message(),
              HasSubstr("frame 5: depth: corrupt or truncated PNG data"));
  std::vector<std::uint8_t> corrupt = png;
  corrupt[45] ^= 0xFF;  // inside IDAT (after signature and IHDR): its CRC no longer matches
  auto decoded = decodeDepthPng(corrupt, "frame 5: depth");
  EXPECT_EQ(decoded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(decoded.status().message(), HasSubstr("frame 5: depth: corrupt or truncated PNG data"));
}

}  // namespace
}  // namespace semmap::storage
