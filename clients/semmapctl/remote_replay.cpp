#include "remote_replay.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <iterator>
#include <mutex>
#include <thread>

namespace semmap::tools {
namespace {

template <typename T>
std::string rawBytes(const std::vector<T>& values) {
  std::string out(values.size() * sizeof(T), '\0');
  // An empty vector's data() may be null, which memcpy must not get even for 0 bytes.
  if (!values.empty()) std::memcpy(out.data(), values.data(), out.size());
  return out;
}

}  // namespace

v1::Frame frameToProto(const Frame& f, const std::string& map) {
  v1::Frame out;
  out.set_map(map);
  out.set_robot_id(f.robot_id);
  out.set_sequence(f.sequence);
  out.set_timestamp_s(f.timestamp_s);
  v1::CameraIntrinsics* k = out.mutable_intrinsics();
  k->set_width(static_cast<std::uint32_t>(f.intrinsics.width));
  k->set_height(static_cast<std::uint32_t>(f.intrinsics.height));
  k->set_fx(f.intrinsics.fx);
  k->set_fy(f.intrinsics.fy);
  k->set_cx(f.intrinsics.cx);
  k->set_cy(f.intrinsics.cy);
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) out.add_t_map_camera(f.T_map_camera(r, c));
  }
  if (const auto* depth = std::get_if<DepthImage>(&f.geometry)) {
    if (const auto* mm = std::get_if<std::vector<std::uint16_t>>(&depth->data)) {
      out.mutable_depth()->set_uint16_mm(rawBytes(*mm));
    } else {
      out.mutable_depth()->set_float32_m(rawBytes(std::get<std::vector<float>>(depth->data)));
    }
  } else {
    const Cloud& points = std::get<OrganizedCloud>(f.geometry).points_camera;
    std::string* xyz = out.mutable_cloud()->mutable_xyz_f32();
    xyz->resize(points.size() * 12);
    for (std::size_t i = 0; i < points.size(); ++i) std::memcpy(xyz->data() + 12 * i, points[i].data(), 12);
  }
  for (const Detection& d : f.detections) {
    v1::Detection* w = out.add_detections();
    w->set_label(d.label);
    w->set_score(d.score);
    w->mutable_box()->set_u_min(d.box.u_min);
    w->mutable_box()->set_v_min(d.box.v_min);
    w->mutable_box()->set_u_max(d.box.u_max);
    w->mutable_box()->set_v_max(d.box.v_max);
    if (!d.mask.empty()) w->set_mask(std::string(d.mask.begin(), d.mask.end()));
  }
  return out;
}

StatusOr<v1::Frame> loadWireFrame(const Dataset& dataset, std::size_t position, const std::string& map,
                                  const std::string& robot_id) {
  StatusOr<Frame> header = loadFrameWithoutDepth(dataset, position);
  if (!header.ok()) return header.status();
  header->robot_id = robot_id;
  header->geometry = DepthImage{std::vector<std::uint16_t>{}};
  v1::Frame out = frameToProto(*header, map);
  const std::string& path = dataset.frames[position].depth_path;
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("cannot open depth image " + path);
  out.mutable_depth()->set_png_uint16_mm(std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()));
  return out;
}

StatusOr<RemoteReplaySummary> replayToServer(const Dataset& dataset, const client::Client& client,
                                             const RemoteReplayOptions& options) {
  const std::size_t stride = std::max<std::size_t>(1, options.stride);
  const std::size_t available = options.first < dataset.frames.size() ? dataset.frames.size() - options.first : 0;
  std::size_t total = (available + stride - 1) / stride;
  if (options.max_frames) total = std::min(total, options.max_frames);
  const std::size_t window = std::max<std::size_t>(1, options.window);

  RemoteReplaySummary summary;
  std::unique_ptr<client::IngestStream> stream = client.ingest();
  std::mutex mutex;  // guards in_flight and replies_done
  std::condition_variable reply_arrived;
  std::size_t in_flight = 0, replies_done = 0;
  bool receiver_done = false;

  const auto started = std::chrono::steady_clock::now();
  std::thread receiver([&] {
    while (std::optional<v1::IngestReply> reply = stream->receive()) {
      if (reply->status().code() == v1::FrameStatus::OK) {
        ++summary.applied;
        summary.map_version = std::max(summary.map_version, reply->map_version());
        summary.timings.push_back(reply->timings());
      } else {
        ++summary.rejected;
        if (summary.first_errors.size() < 5) {
          summary.first_errors.push_back("frame " + std::to_string(reply->sequence()) + ": " +
                                         v1::FrameStatus::Code_Name(reply->status().code()) + ": " +
                                         reply->status().message());
        }
      }
      std::size_t done = 0;
      {
        std::lock_guard lock(mutex);
        --in_flight;
        done = ++replies_done;
      }
      reply_arrived.notify_all();
      if (options.on_reply) options.on_reply(done, total, *reply);
    }
    {
      std::lock_guard lock(mutex);
      receiver_done = true;
    }
    reply_arrived.notify_all();
  });

  Status failure;
  for (std::size_t n = 0; n < total; ++n) {
    StatusOr<v1::Frame> frame =
        loadWireFrame(dataset, options.first + n * stride, options.map, options.robot_id);
    if (!frame.ok()) {
      failure = frame.status();
      break;
    }
    if (options.rate_hz > 0.0) {
      std::this_thread::sleep_until(started + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                  std::chrono::duration<double>(n / options.rate_hz)));
    }
    {
      std::unique_lock lock(mutex);
      reply_arrived.wait(lock, [&] { return in_flight < window || receiver_done; });
      if (receiver_done) break;
      ++in_flight;
    }
    if (!stream->send(*frame)) break;  // the stream broke: finish() says why
    ++summary.frames_sent;
  }
  stream->closeSend();
  receiver.join();
  const Status finished = stream->finish();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (!failure.ok()) return failure;
  if (!finished.ok()) return finished.withContext("ingest stream");
  if (summary.applied + summary.rejected != summary.frames_sent) {
    return Status::Internal("ingest stream ended with " + std::to_string(summary.frames_sent) + " frames sent but " +
                            std::to_string(summary.applied + summary.rejected) + " replies");
  }
  return summary;
}

}  // namespace semmap::tools
