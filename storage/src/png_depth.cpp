#include "semmap/storage/png_depth.h"

#include <png.h>

#include <cstring>
#include <fstream>
#include <iterator>

namespace semmap::storage {
namespace {

struct MemoryReader {
  std::span<const std::uint8_t> bytes;
  std::size_t offset = 0;
};

void readFromMemory(png_structp png, png_bytep out, png_size_t length) {
  auto* reader = static_cast<MemoryReader*>(png_get_io_ptr(png));
  if (reader->bytes.size() - reader->offset < length) png_error(png, "truncated PNG data");
  std::memcpy(out, reader->bytes.data() + reader->offset, length);
  reader->offset += length;
}

// libpng's default handlers print to stderr; errors become our status.
void silentWarning(png_structp, png_const_charp) {}
[[noreturn]] void silentError(png_structp png, png_const_charp) { png_longjmp(png, 1); }

struct Header {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
};

// libpng reports errors by longjmp, which skips destructors and leaves the
// jumping function's changed locals indeterminate: the two functions that
// call setjmp own no C++ object and return false after a jump. What they
// fill belongs to the caller.
bool readHeader(png_structp png, png_infop info, MemoryReader* reader, Header* header) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_read_fn(png, reader, readFromMemory);
  png_set_sig_bytes(png, 8);
  png_read_info(png, info);
  header->width = png_get_image_width(png, info);
  header->height = png_get_image_height(png, info);
  header->bit_depth = png_get_bit_depth(png, info);
  header->color_type = png_get_color_type(png, info);
  return true;
}

// Reads every row (every pass of an Adam7-interlaced image: libpng merges
// them) into `rows`, one pointer per row of width * 2 bytes.
bool readPixels(png_structp png, png_infop info, png_bytep* rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_swap(png);  // PNG stores 16-bit samples big-endian
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != static_cast<std::size_t>(png_get_image_width(png, info)) * 2) return false;
  png_read_image(png, rows);
  png_read_end(png, nullptr);
  return true;
}

// libpng allocates a text chunk at the length its header claims (up to
// 2 GB) before reading it; found by tests/fuzz (png_depth): 100 bytes made
// it allocate and clear 1 GB. So every chunk, up to IEND, must fit in the
// data, which bounds what libpng allocates by what the client sent.
Status checkChunkLengths(std::span<const std::uint8_t> bytes, const std::string& source) {
  constexpr std::size_t kChunkOverhead = 12;  // length, type, CRC
  std::size_t at = 8;                         // after the signature
  while (bytes.size() - at >= kChunkOverhead) {
    const std::uint32_t length = (std::uint32_t{bytes[at]} << 24) | (std::uint32_t{bytes[at + 1]} << 16) |
                                 (std::uint32_t{bytes[at + 2]} << 8) | std::uint32_t{bytes[at + 3]};
    if (length > bytes.size() - at - kChunkOverhead) {
      return Status::InvalidArgument(source + ": corrupt or truncated PNG data (the chunk at byte " +
                                     std::to_string(at) + " claims " + std::to_string(length) +
                                     " bytes, more than the " + std::to_string(bytes.size() - at - kChunkOverhead) +
                                     " that follow)");
    }
    if (std::memcmp(bytes.data() + at + 4, "IEND", 4) == 0) break;
    at += kChunkOverhead + length;
  }
  return Status::Ok();  // (data cut inside a chunk header: libpng reports it truncated)
}

}  // namespace

StatusOr<DepthPng> decodeDepthPng(std::span<const std::uint8_t> bytes, const std::string& source, int max_side,
                                  std::optional<ImageSize> expected) {
  if (bytes.size() < 8 || png_sig_cmp(bytes.data(), 0, 8) != 0) {
    return Status::InvalidArgument(source + " is not a PNG image");
  }
  SEMMAP_RETURN_IF_ERROR(checkChunkLengths(bytes, source));
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, silentError, silentWarning);
  if (!png) return Status::Internal("libpng: cannot create read struct");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return Status::Internal("libpng: cannot create info struct");
  }
  // Frees libpng's state on every return below.
  struct Destroy {
    png_structp& png;
    png_infop& info;
    ~Destroy() { png_destroy_read_struct(&png, &info, nullptr); }
  } destroy{png, info};

  MemoryReader reader{bytes, 8};
  Header header;
  if (!readHeader(png, info, &reader, &header)) {
    return Status::InvalidArgument(source + ": corrupt or truncated PNG data");
  }
  if (header.bit_depth != 16 || header.color_type != PNG_COLOR_TYPE_GRAY) {
    return Status::InvalidArgument(source + ": depth PNG must be 16-bit grayscale (got " +
                                   std::to_string(header.bit_depth) + "-bit, colour type " +
                                   std::to_string(header.color_type) + ")");
  }
  if (header.width > static_cast<png_uint_32>(max_side) || header.height > static_cast<png_uint_32>(max_side)) {
    return Status::InvalidArgument(source + ": depth PNG is " + std::to_string(header.width) + "x" +
                                   std::to_string(header.height) + ", larger than the limit of " +
                                   std::to_string(max_side) + " pixels per side");
  }
  // Checked before allocating: a few bytes of PNG can claim a large image.
  if (expected && (header.width != static_cast<png_uint_32>(expected->width) ||
                   header.height != static_cast<png_uint_32>(expected->height))) {
    return Status::InvalidArgument(source + " is " + std::to_string(header.width) + "x" +
                                   std::to_string(header.height) + " but intrinsics say " +
                                   std::to_string(expected->width) + "x" + std::to_string(expected->height));
  }
  DepthPng out;
  out.width = static_cast<int>(header.width);
  out.height = static_cast<int>(header.height);
  out.millimetres.resize(static_cast<std::size_t>(header.width) * header.height);
  std::vector<png_bytep> rows(header.height);
  for (png_uint_32 row = 0; row < header.height; ++row) {
    rows[row] = reinterpret_cast<png_bytep>(out.millimetres.data() + static_cast<std::size_t>(row) * header.width);
  }
  if (!readPixels(png, info, rows.data())) return Status::InvalidArgument(source + ": corrupt or truncated PNG data");
  return out;
}

StatusOr<DepthPng> readDepthPng(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("cannot open depth image " + path);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return decodeDepthPng(bytes, path);
}

}  // namespace semmap::storage
