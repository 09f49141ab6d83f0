// Fuzzes what semmapd does with one message of an Ingest stream before the
// frame reaches a map's queue (services.cpp): the bytes as they come off the
// wire parsed as semmapd parses them (parseIngestRequest, which must refuse
// what it cannot parse with a message), the map name, then frameFromProto(), which
// decodes the geometry (raw uint16 / float32 depth, 16-bit PNG depth, organized
// cloud) and the detections and runs validateFrame(). The input is the
// request's protobuf wire encoding. A frame that passes must be safe for the
// pipeline's per-pixel reads (DepthView, detectionCovers), which rely on
// validation instead of checking bounds themselves.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/slice.h>

#include "convert.h"
#include "fuzz_check.h"
#include "semmap/v1/ingest.pb.h"

using namespace semmap;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  grpc::Slice slice(data, size);
  grpc::ByteBuffer message(&slice, 1);
  v1::IngestRequest request;
  if (const Status parsed = server::parseIngestRequest(message, 1, &request); !parsed.ok()) {
    SEMMAP_FUZZ_CHECK(parsed.code() == StatusCode::kInvalidArgument && !parsed.message().empty(),
                      "an unparsable message needs INVALID_ARGUMENT and a message");
    return 0;
  }
  const v1::Frame& wire = request.frame();
  const StatusOr<std::string> map = server::mapNameFromProto(wire.map(), "default");
  SEMMAP_FUZZ_CHECK(map.ok() || !map.status().message().empty(), "a map name error needs a message");

  const FrameLimits limits;  // what every map uses unless its config says otherwise
  StatusOr<Frame> frame = server::frameFromProto(wire, limits);
  if (!frame.ok()) {
    SEMMAP_FUZZ_CHECK(!frame.status().message().empty(), "a rejected frame needs a message");
    SEMMAP_FUZZ_CHECK(server::toFrameStatusCode(frame.status().code()) != v1::FrameStatus::OK,
                      "a rejected frame must not be answered OK");
    return 0;
  }
  const Status again = validateFrame(*frame, limits);
  SEMMAP_FUZZ_CHECK(again.ok(), "frameFromProto returned a frame that fails validation: %s", again.message().c_str());

  // Every pixel read the pipeline does (preprocess, visibility, evidence).
  const DepthView depth(*frame);
  const PinholeIntrinsics& k = frame->intrinsics;
  double sum = 0.0;
  for (int v = 0; v < depth.height(); ++v) {
    for (int u = 0; u < depth.width(); ++u) {
      const float z = depth.depthAt(u, v);
      SEMMAP_FUZZ_CHECK(std::isfinite(z) && z >= 0.0f, "depth at (%d, %d) is %f", u, v, static_cast<double>(z));
      sum += z;
    }
  }
  for (const Detection& d : frame->detections) {
    for (double u : {d.box.u_min, d.box.u_max, -1.0, static_cast<double>(k.width)}) {
      for (double v : {d.box.v_min, d.box.v_max, -1.0, static_cast<double>(k.height)}) {
        sum += detectionCovers(d, u, v, k) ? 1.0 : 0.0;
      }
    }
  }
  const CameraProjection projection(*frame);
  const auto pixel = projection.project(Eigen::Vector3f(0.5f, -0.25f, 2.0f));
  if (pixel) sum += pixel->u;
  volatile double sink = sum;  // keeps the reads from being optimized away
  (void)sink;
  return 0;
}
