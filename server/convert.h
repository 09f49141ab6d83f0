// Every conversion between the protobuf API (semmap.v1) and the engine's
// types, and between semmap::Status and grpc::Status, in one place: the
// services only call these.
#pragma once

#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/status.h>

#include <string>

#include "config.h"
#include "event_log.h"
#include "live_map.h"
#include "semmap/core/frame.h"
#include "semmap/core/queries.h"
#include "semmap/v1/ingest.pb.h"
#include "semmap/v1/maps.pb.h"
#include "semmap/v1/query.pb.h"
#include "semmap/v1/types.pb.h"

namespace semmap::server {

grpc::Status toGrpc(const Status& status);
v1::FrameStatus::Code toFrameStatusCode(StatusCode code);

// One message of an Ingest stream as it came off the wire (gRPC delimits
// messages; semmapd parses them itself to answer one it cannot parse):
// INVALID_ARGUMENT naming its place in the stream (`number`, from 1) when
// it is no IngestRequest. Consumes `message`.
Status parseIngestRequest(grpc::ByteBuffer& message, std::uint64_t number, v1::IngestRequest* request);

// Decodes and checks a frame: byte sizes against the intrinsics, PNG depth,
// the pose's 16 values; then validateFrame(). Messages name the frame's
// sequence and the field.
StatusOr<Frame> frameFromProto(const v1::Frame& frame, const FrameLimits& limits);

// The filter is validated (INVALID_ARGUMENT naming `what`, e.g. "subject").
// Checks the filter against `limits` first (what: "filter", "subject", ...,
// for the message), then its values.
StatusOr<ObjectFilter> filterFromProto(const v1::ObjectFilter& filter, const std::string& what,
                                       const QueryLimits& limits);

// Which representations to encode; empty = everything but the point cloud.
struct Representations {
  bool polygon = true, obb = true, centroids = true, z_range = true, likelihood = true, cloud = false;
};
StatusOr<Representations> representationsFromProto(
    const google::protobuf::RepeatedField<int>& requested);

// `evidence` selects the points of the cloud representation (those with
// enough support, as the shapes use).
void objectToProto(const MapObject& object, const Representations& what, const EvidenceConfig& evidence,
                   v1::Object* out);
void changeSetToProto(const ChangeSet& changes, v1::ChangeSet* out);
void timingsToProto(const StageTimings& timings, double decode_ms, double queue_ms, double commit_ms,
                    v1::StageTimings* out);
void eventToProto(const ChangeEvent& event, v1::ChangeEvent* out);
// `event` as a change stream with `filter` shows it; false when the stream
// leaves it out. Without include_tentative the stream follows the confirmed
// map: the change that confirms an object is sent as its creation.
bool streamedChangeToProto(const ChangeEvent& event, const ObjectFilter& filter, const LabelPolicy& labels,
                           v1::ChangeEvent* out);
// A standing query as the engine evaluates it: the filters checked as by
// filterFromProto ("query.subject", ...), ON with the server's `on`.
StatusOr<Relation> relationFromProto(const v1::StandingQuery& query, const QueryLimits& limits, const OnConfig& on);
// `s` with its match count at `map_version`.
void subscriptionToProto(const PublishedSubscription& s, std::uint64_t map_version, v1::Subscription* out);
void transitionToProto(const SubscriptionTransition& t, const std::string& subscription, v1::SubscriptionEvent* out);
void mapInfoToProto(const std::string& name, const MapStats& stats, v1::MapInfo* out);

// `field` names the request's member in the error ("georeference").
StatusOr<storage::Georeference> georeferenceFromProto(const v1::Georeference& g, const std::string& field);
void georeferenceToProto(const storage::Georeference& g, v1::Georeference* out);

// Empty = the server's default map; otherwise the name is validated.
StatusOr<std::string> mapNameFromProto(const std::string& name, const std::string& default_map);

}  // namespace semmap::server
