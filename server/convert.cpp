#include "convert.h"

#include <grpcpp/impl/codegen/proto_utils.h>

#include <chrono>
#include <cmath>
#include <cstring>

#include "map_registry.h"
#include "semmap/storage/png_depth.h"

namespace semmap::server {
namespace {

std::string frameName(const v1::Frame& f) { return "frame " + std::to_string(f.sequence()); }

template <typename T>
std::vector<T> copyLittleEndian(const std::string& bytes) {
  // The wire format is little-endian, as is every platform semmapd builds on.
  static_assert(std::endian::native == std::endian::little);
  std::vector<T> out(bytes.size() / sizeof(T));
  // An empty vector's data() may be null, which memcpy must not get even for 0 bytes.
  if (!out.empty()) std::memcpy(out.data(), bytes.data(), out.size() * sizeof(T));
  return out;
}

Status checkBytes(const v1::Frame& f, const std::string& field, std::size_t got, std::size_t bytes_per_pixel,
                  std::size_t pixels) {
  if (got == pixels * bytes_per_pixel) return Status::Ok();
  return Status::InvalidArgument(frameName(f) + ": " + field + " has " + std::to_string(got) + " bytes but intrinsics " +
                                 std::to_string(f.intrinsics().width()) + "x" + std::to_string(f.intrinsics().height()) +
                                 " need " + std::to_string(pixels * bytes_per_pixel) + " (" +
                                 std::to_string(bytes_per_pixel) + " per pixel)");
}

Point2 point(const v1::Point2& p) { return {p.x(), p.y()}; }

void setPoint(const Point2& p, v1::Point2* out) {
  out->set_x(p.x);
  out->set_y(p.y);
}

}  // namespace

grpc::Status toGrpc(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  grpc::StatusCode code = grpc::StatusCode::UNKNOWN;
  switch (s.code()) {
    case StatusCode::kOk:
      return grpc::Status::OK;
    case StatusCode::kInvalidArgument:
      code = grpc::StatusCode::INVALID_ARGUMENT;
      break;
    case StatusCode::kNotFound:
      code = grpc::StatusCode::NOT_FOUND;
      break;
    case StatusCode::kAlreadyExists:
      code = grpc::StatusCode::ALREADY_EXISTS;
      break;
    case StatusCode::kFailedPrecondition:
      code = grpc::StatusCode::FAILED_PRECONDITION;
      break;
    case StatusCode::kResourceExhausted:
      code = grpc::StatusCode::RESOURCE_EXHAUSTED;
      break;
    case StatusCode::kDataLoss:
      code = grpc::StatusCode::DATA_LOSS;
      break;
    case StatusCode::kInternal:
      code = grpc::StatusCode::INTERNAL;
      break;
    case StatusCode::kUnavailable:
      code = grpc::StatusCode::UNAVAILABLE;
      break;
    case StatusCode::kOutOfRange:
      code = grpc::StatusCode::OUT_OF_RANGE;
      break;
    case StatusCode::kUnauthenticated:
      code = grpc::StatusCode::UNAUTHENTICATED;
      break;
    case StatusCode::kPermissionDenied:
      code = grpc::StatusCode::PERMISSION_DENIED;
      break;
  }
  return grpc::Status(code, s.message());
}

v1::FrameStatus::Code toFrameStatusCode(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return v1::FrameStatus::OK;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
      return v1::FrameStatus::INVALID_ARGUMENT;
    case StatusCode::kNotFound:
      return v1::FrameStatus::NOT_FOUND;
    case StatusCode::kAlreadyExists:
    case StatusCode::kFailedPrecondition:
    case StatusCode::kUnauthenticated:  // (checked when a stream opens, not per frame)
    case StatusCode::kPermissionDenied:
      return v1::FrameStatus::FAILED_PRECONDITION;
    case StatusCode::kResourceExhausted:
      return v1::FrameStatus::RESOURCE_EXHAUSTED;
    case StatusCode::kUnavailable:
      return v1::FrameStatus::UNAVAILABLE;
    case StatusCode::kDataLoss:
    case StatusCode::kInternal:
      return v1::FrameStatus::INTERNAL;
  }
  return v1::FrameStatus::INTERNAL;
}

Status parseIngestRequest(grpc::ByteBuffer& message, std::uint64_t number, v1::IngestRequest* request) {
  if (grpc::SerializationTraits<v1::IngestRequest>::Deserialize(&message, request).ok()) return Status::Ok();
  return Status::InvalidArgument("message " + std::to_string(number) +
                                 " of this stream is not an IngestRequest: truncated or garbled bytes, or a string "
                                 "(map, robot_id, a label) that is not UTF-8; it was skipped");
}

namespace {

std::size_t pixelsOf(const PinholeIntrinsics& k) {
  return static_cast<std::size_t>(k.width) * static_cast<std::size_t>(k.height);
}

// The frame's depth image, whichever of the three encodings it came in.
StatusOr<DepthImage> depthFromProto(const v1::Frame& f, const FrameLimits& limits, const PinholeIntrinsics& k) {
  const v1::DepthImage& d = f.depth();
  const std::size_t pixels = pixelsOf(k);
  DepthImage depth;
  switch (d.data_case()) {
    case v1::DepthImage::kUint16Mm:
      SEMMAP_RETURN_IF_ERROR(checkBytes(f, "depth.uint16_mm", d.uint16_mm().size(), 2, pixels));
      depth.data = copyLittleEndian<std::uint16_t>(d.uint16_mm());
      return depth;
    case v1::DepthImage::kFloat32M:
      SEMMAP_RETURN_IF_ERROR(checkBytes(f, "depth.float32_m", d.float32_m().size(), 4, pixels));
      depth.data = copyLittleEndian<float>(d.float32_m());
      return depth;
    case v1::DepthImage::kPngUint16Mm: {
      const std::string& png = d.png_uint16_mm();
      // The size is checked on the PNG's header, before decoding.
      StatusOr<storage::DepthPng> decoded = storage::decodeDepthPng(
          {reinterpret_cast<const std::uint8_t*>(png.data()), png.size()}, frameName(f) + ": depth.png_uint16_mm",
          limits.max_image_side, storage::ImageSize{k.width, k.height});
      if (!decoded.ok()) return decoded.status();
      depth.data = std::move(decoded->millimetres);
      return depth;
    }
    case v1::DepthImage::DATA_NOT_SET:
      break;
  }
  return Status::InvalidArgument(frameName(f) + ": depth has no data (set uint16_mm, float32_m or png_uint16_mm)");
}

// The frame's depth image or organized cloud.
Status geometryFromProto(const v1::Frame& f, const FrameLimits& limits, Frame& out) {
  switch (f.geometry_case()) {
    case v1::Frame::kDepth: {
      SEMMAP_ASSIGN_OR_RETURN(DepthImage depth, depthFromProto(f, limits, out.intrinsics));
      out.geometry = std::move(depth);
      return Status::Ok();
    }
    case v1::Frame::kCloud: {
      const std::size_t pixels = pixelsOf(out.intrinsics);
      SEMMAP_RETURN_IF_ERROR(checkBytes(f, "cloud.xyz_f32", f.cloud().xyz_f32().size(), 12, pixels));
      const std::vector<float> xyz = copyLittleEndian<float>(f.cloud().xyz_f32());
      OrganizedCloud cloud;
      cloud.points_camera.resize(pixels);
      for (std::size_t i = 0; i < pixels; ++i) cloud.points_camera[i] = {xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
      out.geometry = std::move(cloud);
      return Status::Ok();
    }
    case v1::Frame::GEOMETRY_NOT_SET:
      break;
  }
  return Status::InvalidArgument(frameName(f) + ": the frame has no geometry (set depth or cloud)");
}

// The frame's detections (at most limits.max_detections), masks checked
// against the image size.
Status detectionsFromProto(const v1::Frame& f, const FrameLimits& limits, Frame& out) {
  if (static_cast<std::size_t>(f.detections_size()) > limits.max_detections) {
    return Status::InvalidArgument(frameName(f) + ": " + std::to_string(f.detections_size()) +
                                   " detections exceed the limit of " + std::to_string(limits.max_detections));
  }
  const std::size_t pixels = pixelsOf(out.intrinsics);
  out.detections.reserve(static_cast<std::size_t>(f.detections_size()));
  for (int i = 0; i < f.detections_size(); ++i) {
    const v1::Detection& d = f.detections(i);
    Detection det;
    det.label = d.label();
    det.score = d.score();
    det.box = {d.box().u_min(), d.box().v_min(), d.box().u_max(), d.box().v_max()};
    if (!d.mask().empty()) {
      if (d.mask().size() != pixels) {
        return Status::InvalidArgument(frameName(f) + ": detections[" + std::to_string(i) + "].mask has " +
                                       std::to_string(d.mask().size()) + " bytes but the image has " +
                                       std::to_string(pixels) + " pixels");
      }
      det.mask.assign(d.mask().begin(), d.mask().end());
    }
    out.detections.push_back(std::move(det));
  }
  return Status::Ok();
}

}  // namespace

StatusOr<Frame> frameFromProto(const v1::Frame& f, const FrameLimits& limits) {
  Frame out;
  out.sequence = f.sequence();
  out.timestamp_s = f.timestamp_s();
  out.robot_id = f.robot_id();
  const v1::CameraIntrinsics& k = f.intrinsics();
  const auto max_side = static_cast<std::uint32_t>(limits.max_image_side);
  if (k.width() == 0 || k.height() == 0 || k.width() > max_side || k.height() > max_side) {
    return Status::InvalidArgument(frameName(f) + ": intrinsics.width and height must be 1.." +
                                   std::to_string(max_side) + " (got " + std::to_string(k.width()) + "x" +
                                   std::to_string(k.height()) + ")");
  }
  out.intrinsics = {static_cast<int>(k.width()), static_cast<int>(k.height()), k.fx(), k.fy(), k.cx(), k.cy()};
  if (f.t_map_camera_size() != 16) {
    return Status::InvalidArgument(frameName(f) + ": t_map_camera must have 16 values (4x4 row-major), got " +
                                   std::to_string(f.t_map_camera_size()));
  }
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) out.T_map_camera(r, c) = f.t_map_camera(4 * r + c);
  }
  SEMMAP_RETURN_IF_ERROR(geometryFromProto(f, limits, out));
  SEMMAP_RETURN_IF_ERROR(detectionsFromProto(f, limits, out));
  SEMMAP_RETURN_IF_ERROR(validateFrame(out, limits));
  return out;
}

namespace {

// A filter's region and how footprints are tested against it.
Status regionFromProto(const v1::Region& r, const std::string& what, ObjectFilter& out) {
  switch (r.shape_case()) {
    case v1::Region::kBox:
      out.region = Box2{point(r.box().min()), point(r.box().max())};
      break;
    case v1::Region::kPolygon: {
      Polygon2 polygon;
      for (const v1::Point2& p : r.polygon().vertices()) polygon.push_back(point(p));
      out.region = std::move(polygon);
      break;
    }
    case v1::Region::kCircle:
      out.region = CircleRegion{point(r.circle().center()), r.circle().radius_m()};
      break;
    case v1::Region::SHAPE_NOT_SET:
      return Status::InvalidArgument(what + " filter: region is set but has no box, polygon or circle");
  }
  switch (r.test()) {
    case v1::Region::CENTROID:
      out.region_test = RegionTest::kCentroid;
      return Status::Ok();
    case v1::Region::INTERSECTS:
      out.region_test = RegionTest::kIntersects;
      return Status::Ok();
    case v1::Region::WITHIN:
      out.region_test = RegionTest::kWithin;
      return Status::Ok();
    default:
      return Status::InvalidArgument(what + " filter: region test " + std::to_string(r.test()) +
                                     " is unknown (CENTROID, INTERSECTS or WITHIN)");
  }
}

}  // namespace

StatusOr<ObjectFilter> filterFromProto(const v1::ObjectFilter& f, const std::string& what,
                                       const QueryLimits& limits) {
  const auto over = [&](const std::string& field, std::size_t count, std::size_t limit, const char* key) {
    return Status::InvalidArgument(what + "." + field + ": " + std::to_string(count) + " is more than the server takes (" +
                                   std::to_string(limit) + ", query_limits." + key + ")");
  };
  if (static_cast<std::size_t>(f.labels_size()) > limits.max_labels) {
    return over("labels", f.labels_size(), limits.max_labels, "max_labels");
  }
  if (static_cast<std::size_t>(f.ids_size()) > limits.max_ids) return over("ids", f.ids_size(), limits.max_ids, "max_ids");
  if (f.region().has_polygon() &&
      static_cast<std::size_t>(f.region().polygon().vertices_size()) > limits.max_region_vertices) {
    return over("region.polygon.vertices", f.region().polygon().vertices_size(), limits.max_region_vertices,
                "max_region_vertices");
  }
  for (const std::string& term : f.labels()) {
    if (term.size() > limits.max_term_length) {
      return over("labels[] length", term.size(), limits.max_term_length, "max_term_length");
    }
  }
  if (f.seen_by().size() > limits.max_term_length) {
    return over("seen_by length", f.seen_by().size(), limits.max_term_length, "max_term_length");
  }
  ObjectFilter out;
  out.labels.assign(f.labels().begin(), f.labels().end());
  for (std::uint64_t id : f.ids()) out.ids.push_back(ObjectId{id});
  out.min_likelihood = f.min_likelihood();
  out.limit = f.limit();
  out.seen_by = f.seen_by();
  out.include_tentative = f.include_tentative();
  if (f.has_region()) SEMMAP_RETURN_IF_ERROR(regionFromProto(f.region(), what, out));
  Status valid = out.validate();
  if (!valid.ok()) return Status::InvalidArgument(what + " " + valid.message());
  return out;
}

StatusOr<Representations> representationsFromProto(const google::protobuf::RepeatedField<int>& requested) {
  Representations r;
  if (requested.empty()) return r;
  r = Representations{false, false, false, false, false, false};
  for (int value : requested) {
    switch (value) {
      case v1::REPRESENTATION_POLYGON:
        r.polygon = true;
        break;
      case v1::REPRESENTATION_OBB:
        r.obb = true;
        break;
      case v1::REPRESENTATION_CENTROIDS:
        r.centroids = true;
        break;
      case v1::REPRESENTATION_Z_RANGE:
        r.z_range = true;
        break;
      case v1::REPRESENTATION_LIKELIHOOD:
        r.likelihood = true;
        break;
      case v1::REPRESENTATION_POINT_CLOUD:
        r.cloud = true;
        break;
      default:
        return Status::InvalidArgument("representations: unknown value " + std::to_string(value) +
                                       " (use POLYGON, OBB, CENTROIDS, Z_RANGE, LIKELIHOOD or POINT_CLOUD)");
    }
  }
  return r;
}

void objectToProto(const MapObject& o, const Representations& what, const EvidenceConfig& evidence,
                   v1::Object* out) {
  out->set_id(o.id.value);
  out->set_label(o.label);
  out->set_version(o.version);
  out->set_last_changed_map_version(o.last_changed_map_version);
  for (const auto& [label, score] : o.label_scores) (*out->mutable_label_scores())[label] = score;
  out->set_point_count(static_cast<std::uint32_t>(o.shapes.point_count));
  out->set_total_observations(o.total_observations);
  out->set_first_seen_s(o.first_seen_s);
  out->set_last_seen_s(o.last_seen_s);
  out->set_merges_since_refinement(static_cast<std::uint32_t>(o.merges_since_refinement));
  out->set_confirmed(o.belief.confirmed());
  out->set_existence(o.belief.probability());
  for (const auto& [robot, sighting] : o.seen_by) {
    v1::RobotSighting* s = out->add_seen_by();
    s->set_robot_id(robot);
    s->set_first_seen_s(sighting.first_seen_s);
    s->set_last_seen_s(sighting.last_seen_s);
    s->set_observations(sighting.observations);
  }
  const ObjectShapes& s = o.shapes;
  if (what.polygon) {
    v1::Polygon* polygon = out->mutable_footprint();
    for (const Point2& p : s.footprint) setPoint(p, polygon->add_vertices());
  }
  if (what.obb) {
    v1::OrientedBox* obb = out->mutable_obb();
    setPoint(s.obb.center, obb->mutable_center());
    obb->set_length_m(s.obb.length_m);
    obb->set_width_m(s.obb.width_m);
    obb->set_yaw_rad(s.obb.yaw_rad);
  }
  if (what.centroids) {
    setPoint(s.centroid_2d, out->mutable_centroid_2d());
    out->mutable_centroid_3d()->set_x(s.centroid_3d.x());
    out->mutable_centroid_3d()->set_y(s.centroid_3d.y());
    out->mutable_centroid_3d()->set_z(s.centroid_3d.z());
  }
  if (what.z_range) {
    out->mutable_z_range()->set_min_m(s.z_min_m);
    out->mutable_z_range()->set_max_m(s.z_max_m);
  }
  if (what.likelihood) {
    v1::Likelihood* l = out->mutable_likelihood();
    l->set_value(o.likelihood);
    l->set_hits(static_cast<std::uint32_t>(o.existence.hits()));
    l->set_misses(static_cast<std::uint32_t>(o.existence.misses()));
    for (bool hit : o.existence.window()) l->add_window(hit);
  }
  if (what.cloud) {
    const Cloud points = shapePoints(o.cloud, evidence);
    v1::PointCloud* cloud = out->mutable_cloud();
    cloud->set_point_count(static_cast<std::uint32_t>(points.size()));
    std::string* bytes = cloud->mutable_xyz_f32();
    bytes->resize(points.size() * 12);
    for (std::size_t i = 0; i < points.size(); ++i) std::memcpy(bytes->data() + 12 * i, points[i].data(), 12);
  }
}

void changeSetToProto(const ChangeSet& changes, v1::ChangeSet* out) {
  auto add = [](const std::vector<ObjectChange>& from, google::protobuf::RepeatedPtrField<v1::ObjectChange>* to) {
    for (const ObjectChange& c : from) {
      v1::ObjectChange* p = to->Add();
      p->set_id(c.id.value);
      p->set_version(c.version);
    }
  };
  add(changes.created, out->mutable_created());
  add(changes.updated, out->mutable_updated());
  add(changes.removed, out->mutable_removed());
}

void timingsToProto(const StageTimings& t, double decode_ms, double queue_ms, double commit_ms,
                    v1::StageTimings* out) {
  out->set_commit_ms(commit_ms);
  out->set_decode_ms(decode_ms);
  out->set_transform_ms(t.transform_ms);
  out->set_preprocess_ms(t.preprocess_ms);
  out->set_segmentation_ms(t.segmentation_ms);
  out->set_assignment_ms(t.assignment_ms);
  out->set_association_ms(t.association_ms);
  out->set_likelihood_ms(t.likelihood_ms);
  out->set_total_ms(t.total_ms);
  out->set_queue_ms(queue_ms);
}

void eventToProto(const ChangeEvent& e, v1::ChangeEvent* out) {
  switch (e.kind) {
    case ChangeEvent::Kind::kCreated:
      out->set_kind(v1::ChangeEvent::CREATED);
      break;
    case ChangeEvent::Kind::kUpdated:
      out->set_kind(v1::ChangeEvent::UPDATED);
      break;
    case ChangeEvent::Kind::kRemoved:
      out->set_kind(v1::ChangeEvent::REMOVED);
      break;
  }
  out->set_map_version(e.map_version);
  out->set_object_id(e.object_id.value);
  out->set_object_version(e.object_version);
  if (e.object) objectToProto(*e.object, Representations{}, EvidenceConfig{}, out->mutable_object());
  out->set_robot_id(e.robot_id);
  out->set_timestamp_s(e.timestamp_s);
  out->set_recorded_unix_s(e.recorded_unix_s);
  out->set_confirms(e.confirms);
}

StatusOr<Relation> relationFromProto(const v1::StandingQuery& query, const QueryLimits& limits, const OnConfig& on) {
  Relation r;
  switch (query.relation()) {
    case v1::StandingQuery::MATCHES:
      r.kind = Relation::Kind::kMatches;
      break;
    case v1::StandingQuery::ON:
      r.kind = Relation::Kind::kOn;
      break;
    case v1::StandingQuery::NEAR:
      r.kind = Relation::Kind::kNear;
      break;
    default:
      return Status::InvalidArgument("query.relation: give MATCHES, ON or NEAR");
  }
  SEMMAP_ASSIGN_OR_RETURN(r.subject, filterFromProto(query.subject(), "query.subject", limits));
  if (r.kind == Relation::Kind::kMatches) {
    if (query.has_reference() || query.within_m() != 0.0) {
      return Status::InvalidArgument(
          "query: MATCHES takes only a subject filter (reference and within_m are for "
          "ON and NEAR)");
    }
  } else {
    SEMMAP_ASSIGN_OR_RETURN(r.reference, filterFromProto(query.reference(), "query.reference", limits));
  }
  if (r.kind == Relation::Kind::kNear) {
    if (!(std::isfinite(query.within_m()) && query.within_m() >= 0.0)) {
      return Status::InvalidArgument("query.within_m: a finite distance >= 0 in metres");
    }
    r.within_m = query.within_m();
  } else if (query.within_m() != 0.0) {
    return Status::InvalidArgument("query.within_m is for NEAR only");
  }
  r.on = on;
  return r;
}

void subscriptionToProto(const PublishedSubscription& s, std::uint64_t map_version, v1::Subscription* out) {
  out->set_name(s.spec->name);
  (void)out->mutable_query()->ParseFromString(s.spec->definition);  // encoded by the API from a valid message
  out->set_created_map_version(s.spec->created_map_version);
  out->set_created_unix_s(s.spec->created_unix_s);
  out->set_match_count(static_cast<std::uint32_t>(s.matches->size()));
  out->set_map_version(map_version);
}

void transitionToProto(const SubscriptionTransition& t, const std::string& subscription, v1::SubscriptionEvent* out) {
  out->set_kind(t.kind == SubscriptionTransition::Kind::kEnter ? v1::SubscriptionEvent::ENTER
                                                               : v1::SubscriptionEvent::EXIT);
  out->set_map_version(t.map_version);
  out->set_subscription(subscription);
  const auto object = [](const std::shared_ptr<const MapObject>& state, ObjectId id, v1::Object* o) {
    if (state) {
      objectToProto(*state, Representations{}, EvidenceConfig{}, o);
    } else {
      o->set_id(id.value);
    }
  };
  object(t.subject_state, t.subject, out->mutable_subject());
  if (t.reference) object(t.reference_state, *t.reference, out->mutable_reference());
  out->set_robot_id(t.robot_id);
  out->set_timestamp_s(t.timestamp_s);
  out->set_recorded_unix_s(t.recorded_unix_s);
}

// A removal whose last state is unknown is always sent: a client that never
// saw the object ignores it.
bool streamedChangeToProto(const ChangeEvent& event, const ObjectFilter& filter, const LabelPolicy& labels,
                           v1::ChangeEvent* out) {
  if (event.object && !filter.matches(*event.object, labels)) return false;
  eventToProto(event, out);
  if (!filter.include_tentative && event.confirms && event.kind != ChangeEvent::Kind::kRemoved) {
    out->set_kind(v1::ChangeEvent::CREATED);
  }
  return true;
}

namespace {

// A frame applied more than this long after its timestamp is no live
// robot's: its timestamps are not Unix time (RobotStats.lag_s).
constexpr double kMaxPlausibleLagS = 24 * 3600.0;

}  // namespace

void mapInfoToProto(const std::string& name, const MapStats& s, v1::MapInfo* out) {
  out->set_name(name);
  out->set_object_count(s.object_count);
  out->set_frames_applied(s.frames_applied);
  out->set_frames_rejected(s.frames_rejected);
  out->set_map_version(s.map_version);
  out->set_last_frame_timestamp_s(s.last_frame_timestamp_s);
  out->set_last_update_unix_s(s.last_update_unix_s);
  out->set_queue_depth(static_cast<std::uint32_t>(s.queue_depth));
  out->set_loading_point_clouds(s.loading_point_clouds);
  if (s.georeference) georeferenceToProto(*s.georeference, out->mutable_georeference());
  for (const auto& [robot, r] : s.robots) {
    v1::RobotStats* stats = out->add_robots();
    stats->set_robot_id(robot);
    stats->set_frames_applied(r.frames_applied);
    stats->set_frames_rejected(r.frames_rejected);
    stats->set_last_frame_timestamp_s(r.last_frame_timestamp_s);
    stats->set_last_frame_unix_s(r.last_frame_unix_s);
    const double lag_s = r.last_frame_unix_s - r.last_frame_timestamp_s;
    if (r.frames_applied && std::abs(lag_s) <= kMaxPlausibleLagS) stats->set_lag_s(lag_s);
    for (double v : r.last_t_map_camera) stats->add_last_t_map_camera(v);
    stats->set_horizontal_fov_rad(r.horizontal_fov_rad);
    stats->set_view_range_m(s.view_range_m);
  }
}

StatusOr<storage::Georeference> georeferenceFromProto(const v1::Georeference& g, const std::string& field) {
  // proto3 doubles have no presence: a missing one would be 0, a place.
  if (!g.has_latitude_deg() || !g.has_longitude_deg()) {
    return Status::InvalidArgument(field +
                                   " needs latitude_deg and longitude_deg (altitude_m and "
                                   "x_axis_heading_deg default to 0)");
  }
  const storage::Georeference out{g.latitude_deg(), g.longitude_deg(), g.altitude_m(), g.x_axis_heading_deg()};
  SEMMAP_RETURN_IF_ERROR(out.validate(field));
  return out;
}

void georeferenceToProto(const storage::Georeference& g, v1::Georeference* out) {
  out->set_latitude_deg(g.latitude_deg);
  out->set_longitude_deg(g.longitude_deg);
  out->set_altitude_m(g.altitude_m);
  out->set_x_axis_heading_deg(g.x_axis_heading_deg);
}

StatusOr<std::string> mapNameFromProto(const std::string& name, const std::string& default_map) {
  if (name.empty()) return default_map;
  SEMMAP_RETURN_IF_ERROR(validateMapName(name));
  return name;
}

}  // namespace semmap::server
