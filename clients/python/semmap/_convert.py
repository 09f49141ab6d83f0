"""Conversion between the client's dataclasses and the generated messages.

All proto <-> Python conversion lives here, so the wrapper in client.py only
builds requests and calls stubs.
"""

from __future__ import annotations

import time
from typing import Any, Iterable, List, Optional, Tuple

import grpc

from .errors import InvalidArgument
from .types import (
    Box,
    ChangeEvent,
    ChangeKind,
    ChangeSet,
    Circle,
    Depth,
    Filter,
    Frame,
    FrozenMapping,
    FrameResult,
    Likelihood,
    Georeference,
    MapInfo,
    Object,
    ObjectChange,
    OrientedBox,
    Pair,
    Point2,
    Point3,
    PointCloud,
    Polygon,
    Region,
    Relation,
    Representation,
    RobotSighting,
    RobotStats,
    Selector,
    StageTimings,
    StandingQuery,
    Subscription,
    SubscriptionEvent,
    TransitionKind,
    ZRange,
)
from .v1 import ingest_pb2, maps_pb2, query_pb2, types_pb2

_REPRESENTATIONS = {
    Representation.POLYGON: types_pb2.REPRESENTATION_POLYGON,
    Representation.OBB: types_pb2.REPRESENTATION_OBB,
    Representation.CENTROIDS: types_pb2.REPRESENTATION_CENTROIDS,
    Representation.Z_RANGE: types_pb2.REPRESENTATION_Z_RANGE,
    Representation.LIKELIHOOD: types_pb2.REPRESENTATION_LIKELIHOOD,
    Representation.POINT_CLOUD: types_pb2.REPRESENTATION_POINT_CLOUD,
}
_ALL_BUT_CLOUD = tuple(r for r in Representation if r is not Representation.POINT_CLOUD)

_KINDS = {
    query_pb2.ChangeEvent.CREATED: ChangeKind.CREATED,
    query_pb2.ChangeEvent.UPDATED: ChangeKind.UPDATED,
    query_pb2.ChangeEvent.REMOVED: ChangeKind.REMOVED,
}

_RELATIONS = {
    Relation.MATCHES: query_pb2.StandingQuery.MATCHES,
    Relation.ON: query_pb2.StandingQuery.ON,
    Relation.NEAR: query_pb2.StandingQuery.NEAR,
}

_TRANSITIONS = {
    query_pb2.SubscriptionEvent.INSIDE: TransitionKind.INSIDE,
    query_pb2.SubscriptionEvent.ENTER: TransitionKind.ENTER,
    query_pb2.SubscriptionEvent.EXIT: TransitionKind.EXIT,
    query_pb2.SubscriptionEvent.SYNCED: TransitionKind.SYNCED,
}

_REGION_TESTS = {
    types_pb2.Region.CENTROID: "centroid",
    types_pb2.Region.INTERSECTS: "intersects",
    types_pb2.Region.WITHIN: "within",
}

# FrameStatus.Code values are gRPC's status codes.
_STATUS_CODES = {code.value[0]: code for code in grpc.StatusCode}


# --- Requests ------------------------------------------------------------------


def representations(requested: Optional[Iterable[Any]], cloud: bool = False) -> List[types_pb2.Representation]:
    """Proto representations: ``None`` = the server's default (all but the
    cloud), ``cloud`` adds the point cloud to whatever else is asked for."""
    if requested is None and not cloud:
        return []
    chosen = list(_ALL_BUT_CLOUD if requested is None else requested)
    if cloud:
        chosen.append(Representation.POINT_CLOUD)
    out: List[types_pb2.Representation] = []
    for r in chosen:
        try:
            out.append(_REPRESENTATIONS[Representation(r)])
        except ValueError:
            names = ", ".join(repr(x.value) for x in Representation)
            raise InvalidArgument(f"representations: unknown {r!r} (use {names})") from None
    return out


def _set_point(p: Point2, out: types_pb2.Point2) -> None:
    out.x, out.y = p.x, p.y


def region_to_proto(region: Region, out: types_pb2.Region) -> None:
    if isinstance(region, Box):
        _set_point(region.min, out.box.min)
        _set_point(region.max, out.box.max)
    elif isinstance(region, Circle):
        _set_point(region.center, out.circle.center)
        out.circle.radius_m = region.radius_m
    elif isinstance(region, Polygon):
        for v in region.vertices:
            _set_point(v, out.polygon.vertices.add())
    else:
        raise InvalidArgument(f"region must be a semmap.Box, Circle or Polygon, got {type(region).__name__}")


def filter_to_proto(f: Filter) -> types_pb2.ObjectFilter:
    out = types_pb2.ObjectFilter()
    labels = [f.labels] if isinstance(f.labels, str) else list(f.labels)
    if not all(isinstance(label, str) for label in labels):
        raise InvalidArgument(f"filter labels must be strings, got {labels!r}")
    out.labels.extend(labels)
    ids: List[Any] = [f.ids] if isinstance(f.ids, int) else list(f.ids)
    if not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
        raise InvalidArgument(f"filter ids must be non-negative integers, got {ids!r}")
    out.ids.extend(ids)
    out.min_likelihood = float(f.min_likelihood)
    out.include_tentative = bool(f.include_tentative)
    if f.region is None and f.region_test != "centroid":
        raise InvalidArgument("region_test needs a region (a semmap.Box, Circle or Polygon)")
    if f.region is not None:
        region_to_proto(f.region, out.region)
        tests = {"centroid": types_pb2.Region.CENTROID, "intersects": types_pb2.Region.INTERSECTS,
                 "within": types_pb2.Region.WITHIN}
        if f.region_test not in tests:
            raise InvalidArgument(f"region_test must be one of {', '.join(tests)}, got {f.region_test!r}")
        out.region.test = tests[f.region_test]
    if not isinstance(f.limit, int) or f.limit < 0:
        raise InvalidArgument(f"limit must be an integer >= 0, got {f.limit!r}")
    out.limit = f.limit
    if f.seen_by:
        out.seen_by = f.seen_by
    return out


def standing_query_to_proto(q: StandingQuery) -> query_pb2.StandingQuery:
    out = query_pb2.StandingQuery(relation=_RELATIONS[Relation(q.relation)], subject=filter_to_proto(q.subject))
    if q.reference is not None:
        out.reference.CopyFrom(filter_to_proto(q.reference))
    out.within_m = float(q.within_m)
    return out


def selector_to_filter(selector: Selector, what: str, **defaults: Any) -> Filter:
    """A Filter for a query side given as a label, id, Object, sequence or
    Filter; ``defaults`` (e.g. min_likelihood) apply unless it is a Filter."""
    if isinstance(selector, Filter):
        return selector
    if selector is None:
        return Filter(**defaults)
    if isinstance(selector, str):
        return Filter(labels=[selector], **defaults)
    if isinstance(selector, Object):
        return Filter(ids=[selector.id], **defaults)
    if isinstance(selector, int) and not isinstance(selector, bool):
        return Filter(ids=[selector], **defaults)
    if isinstance(selector, (list, tuple)):
        if all(isinstance(s, str) for s in selector):
            return Filter(labels=list(selector), **defaults)
        if all(isinstance(s, int) and not isinstance(s, bool) for s in selector):
            return Filter(ids=list(selector), **defaults)
    raise InvalidArgument(
        f"{what}: expected a label, an object id, an Object, a list of labels or ids, or a semmap.Filter; "
        f"got {selector!r}"
    )


def frame_to_proto(frame: Frame, sequence: int, robot_id: str, map_name: str) -> ingest_pb2.Frame:
    if not isinstance(frame, Frame):
        raise InvalidArgument(f"ingest takes semmap.Frame objects, got {type(frame).__name__}")
    out = ingest_pb2.Frame(
        map=frame.map if frame.map is not None else map_name,
        robot_id=frame.robot_id if frame.robot_id is not None else robot_id,
        sequence=frame.sequence if frame.sequence is not None else sequence,
        timestamp_s=frame.timestamp_s if frame.timestamp_s is not None else time.time(),
    )
    k = frame.intrinsics
    out.intrinsics.width, out.intrinsics.height = k.width, k.height
    out.intrinsics.fx, out.intrinsics.fy, out.intrinsics.cx, out.intrinsics.cy = k.fx, k.fy, k.cx, k.cy
    out.t_map_camera.extend(frame.t_map_camera)
    if isinstance(frame.depth, Depth):
        setattr(out.depth, frame.depth.encoding, frame.depth.data)
    elif frame.cloud_xyz is not None:
        out.cloud.xyz_f32 = frame.cloud_xyz
    for d in frame.detections:
        w = out.detections.add(label=d.label, score=d.score)
        w.box.u_min, w.box.v_min, w.box.u_max, w.box.v_max = d.box
        if d.mask is not None:
            w.mask = d.mask
    return out


# --- Replies -------------------------------------------------------------------


def object_from_proto(o: types_pb2.Object) -> Object:
    return Object(
        id=o.id,
        label=o.label,
        version=o.version,
        last_changed_map_version=o.last_changed_map_version,
        label_scores=FrozenMapping(o.label_scores),
        point_count=o.point_count,
        total_observations=o.total_observations,
        first_seen_s=o.first_seen_s,
        last_seen_s=o.last_seen_s,
        merges_since_refinement=o.merges_since_refinement,
        confirmed=o.confirmed,
        existence=o.existence,
        seen_by=tuple(
            RobotSighting(s.robot_id, s.first_seen_s, s.last_seen_s, s.observations) for s in o.seen_by
        ),
        footprint=Polygon((v.x, v.y) for v in o.footprint.vertices) if o.HasField("footprint") else None,
        obb=(
            OrientedBox(Point2(o.obb.center.x, o.obb.center.y), o.obb.length_m, o.obb.width_m, o.obb.yaw_rad)
            if o.HasField("obb")
            else None
        ),
        centroid_2d=Point2(o.centroid_2d.x, o.centroid_2d.y) if o.HasField("centroid_2d") else None,
        centroid_3d=(
            Point3(o.centroid_3d.x, o.centroid_3d.y, o.centroid_3d.z) if o.HasField("centroid_3d") else None
        ),
        z_range=ZRange(o.z_range.min_m, o.z_range.max_m) if o.HasField("z_range") else None,
        likelihood=(
            Likelihood(o.likelihood.value, o.likelihood.hits, o.likelihood.misses, tuple(o.likelihood.window))
            if o.HasField("likelihood")
            else None
        ),
        cloud=PointCloud(o.cloud.point_count, o.cloud.xyz_f32) if o.HasField("cloud") else None,
    )


def pair_from_proto(p: query_pb2.ObjectPair) -> Pair:
    return Pair(object_from_proto(p.subject), object_from_proto(p.reference), p.distance_m)


def event_from_proto(e: query_pb2.ChangeEvent) -> ChangeEvent:
    try:
        kind = _KINDS[e.kind]
    except KeyError:
        raise InvalidArgument(f"change event of unknown kind {e.kind} (a newer server?)") from None
    return ChangeEvent(
        kind=kind,
        map_version=e.map_version,
        object_id=e.object_id,
        object_version=e.object_version,
        object=object_from_proto(e.object) if e.HasField("object") else None,
        robot_id=e.robot_id,
        timestamp_s=e.timestamp_s,
        recorded_unix_s=e.recorded_unix_s,
        confirms=e.confirms,
    )


def _point(p: types_pb2.Point2) -> Point2:
    return Point2(p.x, p.y)


def filter_from_proto(f: types_pb2.ObjectFilter) -> Filter:
    region: Optional[Region] = None
    which = f.region.WhichOneof("shape") if f.HasField("region") else None
    if which == "box":
        region = Box(_point(f.region.box.min), _point(f.region.box.max))
    elif which == "circle":
        region = Circle(_point(f.region.circle.center), f.region.circle.radius_m)
    elif which == "polygon":
        region = Polygon(tuple(_point(v) for v in f.region.polygon.vertices))
    return Filter(
        labels=tuple(f.labels),
        ids=tuple(f.ids),
        min_likelihood=f.min_likelihood,
        region=region,
        limit=f.limit,
        seen_by=f.seen_by or None,
        include_tentative=f.include_tentative,
        region_test=_REGION_TESTS.get(f.region.test, "centroid") if region is not None else "centroid",
    )


def subscription_from_proto(s: query_pb2.Subscription) -> Subscription:
    relation = {v: k for k, v in _RELATIONS.items()}.get(s.query.relation)
    if relation is None:
        raise InvalidArgument(f"subscription {s.name!r} has an unknown relation {s.query.relation} (a newer server?)")
    query = StandingQuery(
        relation=relation,
        subject=filter_from_proto(s.query.subject),
        reference=filter_from_proto(s.query.reference) if relation != Relation.MATCHES else None,
        within_m=s.query.within_m,
    )
    return Subscription(s.name, query, s.created_map_version, s.created_unix_s, s.match_count, s.map_version)


def subscription_event_from_proto(e: query_pb2.SubscriptionEvent) -> SubscriptionEvent:
    try:
        kind = _TRANSITIONS[e.kind]
    except KeyError:
        raise InvalidArgument(f"subscription event of unknown kind {e.kind} (a newer server?)") from None
    return SubscriptionEvent(
        kind=kind,
        map_version=e.map_version,
        subscription=e.subscription,
        subject=object_from_proto(e.subject) if e.HasField("subject") else None,
        reference=object_from_proto(e.reference) if e.HasField("reference") else None,
        robot_id=e.robot_id,
        timestamp_s=e.timestamp_s,
        recorded_unix_s=e.recorded_unix_s,
    )


def _changes(items: Iterable[types_pb2.ObjectChange]) -> Tuple[ObjectChange, ...]:
    return tuple(ObjectChange(c.id, c.version) for c in items)


def frame_result_from_proto(r: ingest_pb2.IngestReply) -> FrameResult:
    t = r.timings
    return FrameResult(
        sequence=r.sequence,
        map=r.map,
        robot_id=r.robot_id,
        code=_STATUS_CODES.get(r.status.code, grpc.StatusCode.UNKNOWN),
        message=r.status.message,
        changes=ChangeSet(_changes(r.changes.created), _changes(r.changes.updated), _changes(r.changes.removed)),
        timings=StageTimings(
            decode_ms=t.decode_ms,
            transform_ms=t.transform_ms,
            preprocess_ms=t.preprocess_ms,
            segmentation_ms=t.segmentation_ms,
            assignment_ms=t.assignment_ms,
            association_ms=t.association_ms,
            likelihood_ms=t.likelihood_ms,
            total_ms=t.total_ms,
            queue_ms=t.queue_ms,
            commit_ms=t.commit_ms,
        ),
        map_version=r.map_version,
        observations=r.observations,
        durable=r.durable,
    )


def map_info_from_proto(m: maps_pb2.MapInfo) -> MapInfo:
    return MapInfo(
        name=m.name,
        object_count=m.object_count,
        frames_applied=m.frames_applied,
        frames_rejected=m.frames_rejected,
        map_version=m.map_version,
        last_frame_timestamp_s=m.last_frame_timestamp_s,
        last_update_unix_s=m.last_update_unix_s,
        queue_depth=m.queue_depth,
        robots=tuple(
            RobotStats(
                r.robot_id,
                r.frames_applied,
                r.frames_rejected,
                r.last_frame_timestamp_s,
                r.last_frame_unix_s,
                r.lag_s if r.HasField("lag_s") else None,
            )
            for r in m.robots
        ),
        loading_point_clouds=m.loading_point_clouds,
        georeference=georeference_from_proto(m.georeference) if m.HasField("georeference") else None,
    )


def georeference_from_proto(g: maps_pb2.Georeference) -> Georeference:
    return Georeference(g.latitude_deg, g.longitude_deg, g.altitude_m, g.x_axis_heading_deg)


def georeference_to_proto(g: Georeference) -> maps_pb2.Georeference:
    if not isinstance(g, Georeference):
        raise TypeError(f"georeference must be a semmap.Georeference, not {type(g).__name__}")
    return maps_pb2.Georeference(latitude_deg=g.latitude_deg, longitude_deg=g.longitude_deg,
                                 altitude_m=g.altitude_m, x_axis_heading_deg=g.x_axis_heading_deg)
