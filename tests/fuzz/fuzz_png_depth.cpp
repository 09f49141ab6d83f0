// Fuzzes decodeDepthPng(), which reads the depth PNGs robots send
// (DepthImage.png_uint16_mm) and the dataset reader loads. A decoded image
// must have exactly width x height samples within the side limit, and must
// agree with libpng's own high-level reader (png_read_png), which handles
// every PNG feature (interlacing, ancillary chunks) by itself.
#include <png.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <vector>

#include "fuzz_check.h"
#include "semmap/storage/png_depth.h"

namespace {

// A side limit small enough that decoding stays fast, large enough for real
// frames (640x480) and for the limit check to be reached by small inputs.
constexpr int kFuzzMaxSide = 1024;

struct Reader {
  const std::uint8_t* data;
  std::size_t size, offset;
};

void readMemory(png_structp png, png_bytep out, png_size_t length) {
  auto* r = static_cast<Reader*>(png_get_io_ptr(png));
  if (r->size - r->offset < length) png_error(png, "truncated");
  std::memcpy(out, r->data + r->offset, length);
  r->offset += length;
}

void quiet(png_structp, png_const_charp) {}
void fail(png_structp png, png_const_charp) { png_longjmp(png, 1); }

struct Reference {
  int width = 0, height = 0;
  std::vector<std::uint16_t> samples;
};

// Whether every chunk up to IEND fits in the data. libpng allocates what a
// chunk's length claims before reading it, so the reference is only asked
// about inputs where that costs no more than the input's size.
bool chunksFit(const std::uint8_t* data, std::size_t size) {
  std::size_t at = 8;
  while (size - at >= 12) {
    const std::size_t length = (std::size_t{data[at]} << 24) | (std::size_t{data[at + 1]} << 16) |
                               (std::size_t{data[at + 2]} << 8) | data[at + 3];
    if (length > size - at - 12) return false;
    if (std::memcmp(data + at + 4, "IEND", 4) == 0) return true;
    at += 12 + length;
  }
  return true;
}

// libpng's whole-image reader, for 16-bit greyscale images within the limit;
// nullopt for anything else or any error.
std::optional<Reference> referenceDecode(const std::uint8_t* data, std::size_t size) {
  if (size < 8 || png_sig_cmp(data, 0, 8) != 0 || !chunksFit(data, size)) return std::nullopt;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, fail, quiet);
  if (!png) return std::nullopt;
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return std::nullopt;
  }
  Reader reader{data, size, 0};
  // Only plain C data between setjmp and longjmp.
  Reference* volatile out = nullptr;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    delete out;
    return std::nullopt;
  }
  png_set_read_fn(png, &reader, readMemory);
  png_set_user_limits(png, kFuzzMaxSide, kFuzzMaxSide);
  png_read_png(png, info, PNG_TRANSFORM_SWAP_ENDIAN, nullptr);
  if (png_get_bit_depth(png, info) != 16 || png_get_color_type(png, info) != PNG_COLOR_TYPE_GRAY) {
    png_destroy_read_struct(&png, &info, nullptr);
    return std::nullopt;
  }
  const png_uint_32 width = png_get_image_width(png, info), height = png_get_image_height(png, info);
  png_bytepp rows = png_get_rows(png, info);
  out = new Reference;
  out->width = static_cast<int>(width);
  out->height = static_cast<int>(height);
  out->samples.resize(static_cast<std::size_t>(width) * height);
  for (png_uint_32 y = 0; y < height; ++y) {
    std::memcpy(out->samples.data() + static_cast<std::size_t>(y) * width, rows[y], width * 2);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  Reference result = std::move(*out);
  delete out;
  return result;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto decoded = semmap::storage::decodeDepthPng(std::span(data, size), "fuzz.png", kFuzzMaxSide);
  const std::optional<Reference> reference = referenceDecode(data, size);
  if (!decoded.ok()) {
    SEMMAP_FUZZ_CHECK(!decoded.status().message().empty(), "an error needs a message");
    SEMMAP_FUZZ_CHECK(!reference, "libpng reads this %dx%d 16-bit greyscale PNG but decodeDepthPng says: %s",
                      reference->width, reference->height, decoded.status().message().c_str());
    return 0;
  }
  const semmap::storage::DepthPng& image = *decoded;
  SEMMAP_FUZZ_CHECK(image.width >= 1 && image.height >= 1 && image.width <= kFuzzMaxSide &&
                        image.height <= kFuzzMaxSide,
                    "decoded size %dx%d is outside 1..%d", image.width, image.height, kFuzzMaxSide);
  SEMMAP_FUZZ_CHECK(image.millimetres.size() == static_cast<std::size_t>(image.width) * image.height,
                    "%zu samples for %dx%d", image.millimetres.size(), image.width, image.height);
  SEMMAP_FUZZ_CHECK(reference, "decodeDepthPng accepts a %dx%d image that libpng's reader rejects", image.width,
                    image.height);
  SEMMAP_FUZZ_CHECK(reference->width == image.width && reference->height == image.height &&
                        reference->samples == image.millimetres,
                    "decodeDepthPng's %dx%d pixels differ from libpng's reader's %dx%d", image.width, image.height,
                    reference->width, reference->height);
  return 0;
}
