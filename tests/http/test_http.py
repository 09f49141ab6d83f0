"""semmapd's HTTP/JSON API (docs/HTTP.md) against a real server: every
endpoint gives what the same gRPC call gives, errors carry the gRPC code's
HTTP status and message, and Server-Sent Events resume without gaps."""

from __future__ import annotations

import math
import re
import threading
import time

import pytest

import semmap
from semmap.v1 import maps_pb2, query_pb2, types_pb2
from support import SAMPLE_DIR, start_semmapd

from http_support import Http, as_json


def error_of(response, status: int, code: str) -> str:
    """Checks an error response's status and body; returns its message."""
    assert response.status == status, (response.status, response.body)
    body = response.json()
    assert set(body) == {"error"}, body
    assert body["error"]["code"] == status and body["error"]["status"] == code, body
    assert body["error"]["message"], body
    return body["error"]["message"]


def label_filter(*labels: str) -> types_pb2.ObjectFilter:
    return types_pb2.ObjectFilter(labels=list(labels))


# --- Health, metrics, the dashboard, unknown paths ---


def test_healthz_says_serving(http: Http) -> None:
    assert http.get_json("/healthz") == {"status": "SERVING"}


def test_the_dashboard_is_served_at_the_root(http: Http) -> None:
    r = http.get("/")
    assert r.status == 200 and r.headers["content-type"].startswith("text/html")
    assert b"<html" in r.body.lower()


def test_unknown_paths_and_wrong_methods_are_json_errors(http: Http) -> None:
    assert "no such" in error_of(http.get("/v1/nothing"), 404, "NOT_FOUND")
    assert "no such page" in error_of(http.get("/nothing.html"), 404, "NOT_FOUND")
    r = http.request("PUT", "/v1/maps")
    error_of(r, 405, "INVALID_ARGUMENT")
    assert r.headers["allow"] == "GET, POST"
    assert error_of(http.request("DELETE", "/healthz"), 405, "INVALID_ARGUMENT")
    # Every endpoint's methods come from the route table.
    for path, allow in (("/v1/maps/sample", "GET, PATCH, DELETE"), ("/v1/maps/sample/objects", "GET, POST"),
                        ("/v1/maps/sample/nearest", "GET, POST"), ("/v1/maps/sample/export", "GET"),
                        ("/v1/maps/sample/objects/1", "GET"), ("/v1/maps/sample/events", "GET"),
                        ("/metrics", "GET")):
        r = http.request("PUT", path)
        error_of(r, 405, "INVALID_ARGUMENT")
        assert r.headers["allow"] == allow, path
    assert "no such endpoint" in error_of(http.get("/v1/maps/sample/objects/1/2"), 404, "NOT_FOUND")
    assert "no such endpoint" in error_of(http.request("PUT", "/v1/maps/sample/nothing"), 404, "NOT_FOUND")
    # Doubled and trailing slashes are no matter under /v1/ only.
    assert http.get("/v1/maps/").status == 200
    assert "no such page" in error_of(http.get("//metrics"), 404, "NOT_FOUND")
    assert "no such page" in error_of(http.get("/healthz/"), 404, "NOT_FOUND")
    assert "malformed %-escape" in error_of(http.get("/v1/maps/sample/objects?label=%zz"), 400, "INVALID_ARGUMENT")


def test_metrics_count_frames_objects_queries_and_stage_times(http: Http, sample_map: str, stubs) -> None:
    http.get_json(f"/v1/maps/{sample_map}/objects?label=cup")
    r = http.get("/metrics")
    assert r.status == 200 and r.headers["content-type"].startswith("text/plain; version=0.0.4")
    text = r.body.decode()
    info = stubs[1].GetMap(maps_pb2.GetMapRequest(name=sample_map))
    assert f'semmap_frames_applied_total{{map="{sample_map}"}} {info.frames_applied}' in text
    assert f'semmap_objects{{map="{sample_map}"}} {info.object_count}' in text
    assert f'semmap_queue_depth{{map="{sample_map}"}} 0' in text
    # The sample's frames created objects: their events are held for watchers.
    history = re.search(rf'semmap_watch_history_events{{map="{sample_map}"}} (\d+)', text)
    assert history and int(history.group(1)) > 0, "the map's change events should be counted"
    # Every applied frame was timed, per stage.
    assert f'semmap_frame_stage_seconds_count{{stage="total"}} {info.frames_applied}' in text
    assert 'semmap_frame_stage_seconds_bucket{stage="preprocess",le="+Inf"}' in text
    assert 'semmap_query_seconds_count{method="ListObjects",transport="http"}' in text
    assert 'semmap_http_requests_total{code="200"}' in text
    assert 'semmap_event_streams{transport="http"}' in text
    for line in text.splitlines():  # the exposition format: comments or "name{labels} value"
        if line and not line.startswith("#"):
            name_labels, value = line.rsplit(" ", 1)
            float(value.replace("+Inf", "inf"))


# --- Maps ---


def test_maps_are_listed_created_shown_and_deleted(http: Http, sample_map: str, stubs) -> None:
    listed = http.get_json("/v1/maps")
    assert listed == as_json(stubs[1].ListMaps(maps_pb2.ListMapsRequest()))
    assert {m["name"] for m in listed["maps"]} >= {"default", sample_map}

    r = http.request("POST", "/v1/maps", body={"name": "http-made"})
    assert r.status == 201, r.body
    assert r.json()["name"] == "http-made" and r.json()["object_count"] == "0"
    assert "http-made" in {m["name"] for m in http.get_json("/v1/maps")["maps"]}
    assert "already exists" in error_of(http.request("POST", "/v1/maps", body={"name": "http-made"}), 409,
                                        "ALREADY_EXISTS")
    error_of(http.request("POST", "/v1/maps", body={"name": "bad name!"}), 400, "INVALID_ARGUMENT")
    message = error_of(http.request("POST", "/v1/maps", body={"nmae": "x"}), 400, "INVALID_ARGUMENT")
    assert "semmap.v1.CreateMapRequest" in message
    error_of(http.request("POST", "/v1/maps", raw_body=b"{not json"), 400, "INVALID_ARGUMENT")

    assert http.get_json("/v1/maps/http-made")["name"] == "http-made"
    r = http.request("DELETE", "/v1/maps/http-made")
    assert r.status == 200 and r.json() == {}
    assert "does not exist" in error_of(http.get("/v1/maps/http-made"), 404, "NOT_FOUND")
    error_of(http.request("DELETE", "/v1/maps/http-made"), 404, "NOT_FOUND")


def test_map_info_has_per_robot_stats_and_the_last_camera(http: Http, sample_map: str, stubs) -> None:
    info = http.get_json(f"/v1/maps/{sample_map}")
    assert info == as_json(stubs[1].GetMap(maps_pb2.GetMapRequest(name=sample_map)))
    (robot,) = info["robots"]
    assert robot["robot_id"] == "replay" and int(robot["frames_applied"]) == int(info["frames_applied"])
    assert len(robot["last_t_map_camera"]) == 16 and robot["last_t_map_camera"][15] == 1.0
    assert 0.5 < robot["horizontal_fov_rad"] < 2.0
    assert robot["view_range_m"] > 0


def test_export_is_the_maps_geojson(http: Http, sample_map: str, stubs) -> None:
    r = http.get(f"/v1/maps/{sample_map}/export")
    assert r.status == 200 and r.headers["content-type"] == "application/geo+json"
    geojson = r.json()
    assert geojson["type"] == "FeatureCollection"
    objects = stubs[0].ListObjects(query_pb2.ListObjectsRequest(map=sample_map))
    assert sorted(f["properties"]["id"] for f in geojson["features"]) == sorted(o.id for o in objects.objects)
    error_of(http.get("/v1/maps/nope/export"), 404, "NOT_FOUND")


def test_a_map_is_georeferenced_by_post_and_patch_and_exports_wgs84(http: Http, sample_map: str) -> None:
    origin = {"latitude_deg": 48.137154, "longitude_deg": 11.576124, "altitude_m": 519.25, "x_axis_heading_deg": 30.5}
    r = http.request("POST", "/v1/maps", body={"name": "http-geo", "georeference": origin})
    assert r.status == 201, r.body
    assert r.json()["georeference"] == origin
    assert http.get_json("/v1/maps/http-geo")["georeference"] == origin
    assert "x_axis_heading_deg must be in [0, 360)" in error_of(
        http.request("PATCH", "/v1/maps/http-geo", body={"georeference": dict(origin, x_axis_heading_deg=400)}),
        400, "INVALID_ARGUMENT")
    assert "nothing to update" in error_of(http.request("PATCH", "/v1/maps/http-geo", body={}), 400,
                                           "INVALID_ARGUMENT")
    assert "needs latitude_deg and longitude_deg" in error_of(
        http.request("PATCH", "/v1/maps/http-geo", body={"georeference": {"latitude_deg": 48.1}}), 400,
        "INVALID_ARGUMENT"), "a missing longitude is no longitude 0"
    assert "differs from the path's map 'http-geo'" in error_of(
        http.request("PATCH", "/v1/maps/http-geo", body={"name": "other", "clear_georeference": True}), 400,
        "INVALID_ARGUMENT")
    # The sample map placed on the Earth: its export is WGS84, or metres on request.
    local = http.get(f"/v1/maps/{sample_map}/export").json()
    r = http.request("PATCH", f"/v1/maps/{sample_map}", body={"georeference": origin})
    assert r.status == 200 and r.json()["georeference"] == origin
    wgs84 = http.get(f"/v1/maps/{sample_map}/export").json()
    assert wgs84["frame"] == "WGS84" and wgs84["georeference"] == origin
    lon, lat = wgs84["features"][0]["geometry"]["coordinates"][0][0]
    assert abs(lon - 11.576124) < 1e-3 and abs(lat - 48.137154) < 1e-3, "a few metres from the origin"
    assert http.get(f"/v1/maps/{sample_map}/export?local_frame=true").json() == local
    r = http.request("PATCH", f"/v1/maps/{sample_map}", body={"clear_georeference": True})
    assert r.status == 200 and "georeference" not in r.json()
    assert http.get(f"/v1/maps/{sample_map}/export").json() == local
    assert http.request("DELETE", "/v1/maps/http-geo").status == 200


# --- Queries: the same answers as gRPC ---


def test_objects_with_filters_equal_the_grpc_answer(http: Http, sample_map: str, stubs) -> None:
    query = stubs[0]
    everything = http.get_json(f"/v1/maps/{sample_map}/objects")
    assert everything == as_json(query.ListObjects(query_pb2.ListObjectsRequest(map=sample_map)))
    assert everything["objects"], "the sample has objects"
    first = everything["objects"][0]
    assert "cloud" not in first and "footprint" in first, "everything but the cloud unless asked for"

    cases = {
        "label=cup,chair&min_likelihood=0.5": types_pb2.ObjectFilter(labels=["cup", "chair"], min_likelihood=0.5),
        "label=cup&label=chair": label_filter("cup", "chair"),
        "seen_by=replay&limit=3": types_pb2.ObjectFilter(seen_by="replay", limit=3),
        "seen_by=nobody": types_pb2.ObjectFilter(seen_by="nobody"),
        "box=-1,0,1,2": types_pb2.ObjectFilter(region=types_pb2.Region(
            box=types_pb2.Box2(min=types_pb2.Point2(x=-1, y=0), max=types_pb2.Point2(x=1, y=2)))),
        "circle=0,1,1.5": types_pb2.ObjectFilter(region=types_pb2.Region(
            circle=types_pb2.Circle(center=types_pb2.Point2(x=0, y=1), radius_m=1.5))),
        "polygon=-2,-2,2,-2,2,2,-2,2": types_pb2.ObjectFilter(region=types_pb2.Region(polygon=types_pb2.Polygon(
            vertices=[types_pb2.Point2(x=-2, y=-2), types_pb2.Point2(x=2, y=-2), types_pb2.Point2(x=2, y=2),
                      types_pb2.Point2(x=-2, y=2)]))),
        "box=-1,0,1,2&region_test=within": types_pb2.ObjectFilter(region=types_pb2.Region(
            box=types_pb2.Box2(min=types_pb2.Point2(x=-1, y=0), max=types_pb2.Point2(x=1, y=2)),
            test=types_pb2.Region.WITHIN)),
        "circle=0,1,1.5&region_test=intersects": types_pb2.ObjectFilter(region=types_pb2.Region(
            circle=types_pb2.Circle(center=types_pb2.Point2(x=0, y=1), radius_m=1.5),
            test=types_pb2.Region.INTERSECTS)),
        f"id={first['id']}": types_pb2.ObjectFilter(ids=[int(first["id"])]),
    }
    for params, filter_ in cases.items():
        expected = as_json(query.ListObjects(query_pb2.ListObjectsRequest(map=sample_map, filter=filter_)))
        assert http.get_json(f"/v1/maps/{sample_map}/objects?{params}") == expected, params
        # The POST form takes the request message itself.
        body = {"filter": as_json(filter_)}
        r = http.request("POST", f"/v1/maps/{sample_map}/objects", body=body)
        assert r.status == 200 and r.json() == expected, (params, r.body)
    assert http.get_json(f"/v1/maps/{sample_map}/objects?seen_by=nobody")["objects"] == []


def test_bad_object_queries_are_400_naming_the_problem(http: Http, sample_map: str) -> None:
    base = f"/v1/maps/{sample_map}/objects"
    assert "unknown query parameter 'lable'" in error_of(http.get(f"{base}?lable=cup"), 400, "INVALID_ARGUMENT")
    assert "min_likelihood" in error_of(http.get(f"{base}?min_likelihood=2"), 400, "INVALID_ARGUMENT")
    assert "expected a number" in error_of(http.get(f"{base}?min_likelihood=high"), 400, "INVALID_ARGUMENT")
    assert "XMIN,YMIN,XMAX,YMAX" in error_of(http.get(f"{base}?box=1,2"), 400, "INVALID_ARGUMENT")
    assert "at most one region" in error_of(http.get(f"{base}?box=0,0,1,1&circle=0,0,1"), 400, "INVALID_ARGUMENT")
    assert "polygon" in error_of(http.get(f"{base}?polygon=0,0,1,1"), 400, "INVALID_ARGUMENT")
    assert "centroid, intersects or within" in error_of(http.get(f"{base}?box=0,0,1,1&region_test=inside"), 400,
                                                        "INVALID_ARGUMENT")
    assert "give a region too" in error_of(http.get(f"{base}?region_test=within"), 400, "INVALID_ARGUMENT")
    assert "representations" in error_of(http.get(f"{base}?representations=hologram"), 400, "INVALID_ARGUMENT")
    assert "given 2 times" in error_of(http.get(f"{base}?limit=1&limit=2"), 400, "INVALID_ARGUMENT")
    assert "differs from the path" in error_of(
        http.request("POST", base, body={"map": "other"}), 400, "INVALID_ARGUMENT")
    assert "ListObjectsRequest" in error_of(http.request("POST", base, body={"filtre": {}}), 400, "INVALID_ARGUMENT")
    assert "does not exist" in error_of(http.get("/v1/maps/nope/objects"), 404, "NOT_FOUND")
    # Bounds on one query (query_limits.*), named in the message.
    many = ",".join(f"label{i}" for i in range(65))
    assert "query_limits.max_labels" in error_of(http.get(f"{base}?label={many}"), 400, "INVALID_ARGUMENT")
    ring = ",".join(f"{math.cos(a):.4f},{math.sin(a):.4f}" for a in (i * 2 * math.pi / 1001 for i in range(1001)))
    assert "query_limits.max_region_vertices" in error_of(http.get(f"{base}?polygon={ring}"), 400,
                                                          "INVALID_ARGUMENT")
    assert "max_term_length" in error_of(http.get(f"{base}?seen_by={'r' * 300}"), 400, "INVALID_ARGUMENT")


def test_one_object_with_chosen_representations(http: Http, sample_map: str, stubs) -> None:
    some = http.get_json(f"/v1/maps/{sample_map}/objects?limit=1")["objects"][0]
    path = f"/v1/maps/{sample_map}/objects/{some['id']}"
    assert http.get_json(path) == as_json(
        stubs[0].GetObject(query_pb2.GetObjectRequest(map=sample_map, id=int(some["id"]))))
    with_cloud = http.get_json(f"{path}?representations=point_cloud,polygon")
    assert with_cloud["cloud"]["point_count"] > 0 and with_cloud["cloud"]["xyz_f32"]
    assert with_cloud["footprint"]["vertices"] and "obb" not in with_cloud, "only what was asked for"
    assert "not in map" in error_of(http.get(f"/v1/maps/{sample_map}/objects/999999"), 404, "NOT_FOUND")
    assert "object id" in error_of(http.get(f"/v1/maps/{sample_map}/objects/abc"), 400, "INVALID_ARGUMENT")


def test_nearest_near_and_on_equal_the_grpc_answers(http: Http, sample_map: str, stubs) -> None:
    query = stubs[0]
    base = f"/v1/maps/{sample_map}"
    nearest = http.get_json(f"{base}/nearest?label=chair&x=0.5&y=1.0&k=2")
    assert nearest == as_json(query.Nearest(query_pb2.NearestRequest(
        map=sample_map, point=types_pb2.Point2(x=0.5, y=1.0), k=2, filter=label_filter("chair"))))
    assert len(nearest["neighbours"]) == 2
    assert "needs x and y" in error_of(http.get(f"{base}/nearest?label=chair&x=1"), 400, "INVALID_ARGUMENT")

    near = http.get_json(f"{base}/near?label=cup&to=box&within=0.5")
    assert near == as_json(query.Near(query_pb2.NearRequest(
        map=sample_map, subject=label_filter("cup"), reference=label_filter("box"), within_m=0.5)))
    assert near["pairs"], "the sample has a mug beside the box"
    posted = http.request("POST", f"{base}/near",
                          body={"subject": {"labels": ["cup"]}, "reference": {"labels": ["box"]}, "within_m": 0.5})
    assert posted.status == 200 and posted.json() == near
    assert "within" in error_of(http.get(f"{base}/near?label=cup&to=box"), 400, "INVALID_ARGUMENT")
    assert "near what" in error_of(http.get(f"{base}/near?label=cup&within=1"), 400, "INVALID_ARGUMENT")

    on_table = http.get_json(f"{base}/on?support=table")
    assert on_table == as_json(query.On(query_pb2.OnRequest(map=sample_map, support=label_filter("table"))))
    assert on_table["pairs"], "things stand on the sample's table"
    table_id = on_table["pairs"][0]["reference"]["id"]
    by_id = http.get_json(f"{base}/on?support={table_id}")
    assert by_id == as_json(query.On(query_pb2.OnRequest(
        map=sample_map, support=types_pb2.ObjectFilter(ids=[int(table_id)]))))
    assert "on what" in error_of(http.get(f"{base}/on?label=cup"), 400, "INVALID_ARGUMENT")


def test_changes_since_a_version_or_a_time(http: Http, sample_map: str, stubs) -> None:
    base = f"/v1/maps/{sample_map}/changes"
    all_changes = http.get_json(f"{base}?after_version=0")
    assert all_changes == as_json(stubs[0].ListChanges(query_pb2.ListChangesRequest(map=sample_map,
                                                                                   after_map_version=0)))
    assert any(e["kind"] == "CREATED" for e in all_changes["events"])
    mugs = http.get_json(f"{base}?after_version=0&label=cup&limit=2")
    assert 0 < len(mugs["events"]) <= 2 and all(e["object"]["label"] == "Mug" for e in mugs["events"])
    assert http.get_json(f"{base}?after_time={time.time() + 3600}")["events"] == []
    assert http.get_json(f"{base}?after_time=0")["events"] == all_changes["events"]
    assert "exactly one" in error_of(http.get(f"{base}?after_version=1&after_time=1"), 400, "INVALID_ARGUMENT")
    assert "exactly one" in error_of(http.get(base), 400, "INVALID_ARGUMENT")


# --- Server-Sent Events ---


def stream_frames(server, map_name: str, robot: str, frames) -> None:
    with semmap.Client(server.address, map=map_name) as c:
        results = c.ingest(frames, robot_id=robot).results()
    assert all(r.ok for r in results)


def test_events_stream_changes_live_and_resume_with_last_event_id(http: Http, server) -> None:
    dataset = semmap.dataset.load(SAMPLE_DIR)
    assert http.request("POST", "/v1/maps", body={"name": "live"}).status == 201
    stream = http.events("/v1/maps/live/events")
    assert stream.status == 200 and stream.headers["content-type"] == "text/event-stream"
    stream_frames(server, "live", "robot-a", list(dataset.iter_frames(0, 6)))
    changes = http.get_json("/v1/maps/live/changes?after_version=0")["events"]
    assert changes, "six frames created objects"
    events = stream.take(len(changes))
    assert [e.data for e in events] == changes, "the stream carries the change log's events, in order"
    assert all(e.name == "change" for e in events)
    # An id on the last event of each version only.
    for i, e in enumerate(events):
        last_of_version = i + 1 == len(events) or events[i + 1].data["map_version"] != e.data["map_version"]
        assert (e.id == e.data["map_version"]) if last_of_version else e.id is None, (i, e.id)
    stream.close()

    # A client that saw up to some version resumes after it: nothing lost,
    # nothing repeated, then live events follow.
    seen = events[len(events) // 2].data["map_version"]
    resumed = http.events("/v1/maps/live/events", last_event_id=seen)
    expected = [e for e in changes if int(e["map_version"]) > int(seen)]
    assert [e.data for e in resumed.take(len(expected))] == expected
    stream_frames(server, "live", "robot-b", list(dataset.iter_frames(6, 8)))
    newer = http.get_json(f"/v1/maps/live/changes?after_version={changes[-1]['map_version']}")["events"]
    assert newer and all(e["robot_id"] == "robot-b" for e in newer)
    assert [e.data for e in resumed.take(len(newer))] == newer
    resumed.close()

    # after_version in the URL works like Last-Event-ID; filters apply.
    mugs = http.events(f"/v1/maps/live/events?after_version=0&label=cup")
    expected_mugs = [e for e in changes + newer if e["object"]["label"] == "Mug"]
    assert [e.data for e in mugs.take(len(expected_mugs))] == expected_mugs
    mugs.close()

    # Deleting the map ends its streams with NOT_FOUND.
    watching = http.events("/v1/maps/live/events")
    assert http.request("DELETE", "/v1/maps/live").status == 200
    ended = watching.next(timeout_s=30)
    assert ended is not None and ended.name == "error" and ended.data["error"]["status"] == "NOT_FOUND"
    assert watching.next(timeout_s=30) is None, "then the stream ends"


def test_event_stream_errors(http: Http, semmapd_binary: str, tmp_path) -> None:
    assert "does not exist" in error_of(http.get("/v1/maps/nope/events"), 404, "NOT_FOUND")
    assert "Last-Event-ID" in error_of(http.get("/v1/maps/default/events", headers={"Last-Event-ID": "x"}), 400,
                                       "INVALID_ARGUMENT")
    # A server that keeps few events: a client too far behind is told so.
    small = start_semmapd(semmapd_binary, tmp_path / "small",
                          ["--server.watch_history_events=3", "--server.sse_keepalive_s=0.2"])
    try:
        small_http = Http(small.http_address)
        stream_frames(small, "default", "robot-a", list(semmap.dataset.load(SAMPLE_DIR).iter_frames(0, 6)))
        behind = small_http.events("/v1/maps/default/events?after_version=0")
        ended = behind.next(timeout_s=30)
        assert ended is not None and ended.name == "error", ended
        assert ended.data["error"]["status"] == "OUT_OF_RANGE" and ended.data["error"]["code"] == 400
        # Idle streams get keepalive comments.
        idle = small_http.events("/v1/maps/default/events")
        idle.wait_for_comments(3, timeout_s=30)
        assert idle.comments[-1] == "keepalive"
        idle.close()
    finally:
        assert small.stop() == 0
    # A body over server.max_message_bytes is refused.
    tight = start_semmapd(semmapd_binary, tmp_path / "tight", ["--server.max_message_bytes=2000"])
    try:
        big = Http(tight.http_address).request("POST", "/v1/maps/default/objects", raw_body=b"{" + b" " * 5000 + b"}")
        assert "larger than server.max_message_bytes" in error_of(big, 413, "RESOURCE_EXHAUSTED")
    finally:
        assert tight.stop() == 0


def test_shutdown_ends_event_streams_with_unavailable(semmapd_binary: str, tmp_path) -> None:
    server = start_semmapd(semmapd_binary, tmp_path / "stopping")
    stream = Http(server.http_address).events("/v1/maps/default/events")
    assert stream.status == 200
    stopper = threading.Thread(target=server.stop)
    stopper.start()
    ended = stream.next(timeout_s=30)
    stopper.join()
    assert ended is not None and ended.name == "error" and ended.data["error"]["status"] == "UNAVAILABLE"
    assert ended.data["error"]["code"] == 503
    assert server.process.returncode == 0


# --- Access control ---

TOKENS = """
[auth.tokens]
dashboard = { token = "read-only-0123456789", roles = ["read"] }
ops = { token = "operator-0123456789a", roles = ["admin"] }
"""


def test_tokens_guard_every_endpoint_but_health_and_the_dashboard(semmapd_binary: str, tmp_path) -> None:
    (tmp_path / "semmapd.toml").write_text(TOKENS)
    server = start_semmapd(semmapd_binary, tmp_path / "guarded", ["--config", str(tmp_path / "semmapd.toml")])
    try:
        http = Http(server.http_address)
        read = {"Authorization": "Bearer read-only-0123456789"}
        admin = {"Authorization": "Bearer operator-0123456789a"}
        assert http.get_json("/healthz") == {"status": "SERVING"}
        assert http.get("/").status == 200, "the page itself is public; its API calls are not"

        missing = http.get("/v1/maps")
        assert "needs a token" in error_of(missing, 401, "UNAUTHENTICATED")
        assert missing.headers["www-authenticate"].startswith("Bearer")
        error_of(http.get("/v1/maps", headers={"Authorization": "Bearer wrong-0123456789abcdef"}), 401,
                 "UNAUTHENTICATED")
        error_of(http.get("/metrics"), 401, "UNAUTHENTICATED")
        assert "the event stream needs a token" in error_of(http.get("/v1/maps/default/events"), 401,
                                                            "UNAUTHENTICATED")
        # A wrong method or an unknown endpoint is told before the token is asked for.
        error_of(http.request("PUT", "/v1/maps"), 405, "INVALID_ARGUMENT")
        error_of(http.get("/v1/maps/default/nothing"), 404, "NOT_FOUND")

        assert http.get("/v1/maps", headers=read).status == 200
        assert http.get("/metrics", headers=read).status == 200
        assert http.get("/v1/maps/default/objects?label=cup", headers=read).status == 200
        denied = http.request("POST", "/v1/maps", body={"name": "lab"}, headers=read)
        assert "may not call POST /v1/maps" in error_of(denied, 403, "PERMISSION_DENIED")
        error_of(http.request("DELETE", "/v1/maps/default", headers=read), 403, "PERMISSION_DENIED")
        assert http.request("POST", "/v1/maps", body={"name": "lab"}, headers=admin).status == 201
        assert http.request("DELETE", "/v1/maps/lab", headers=admin).status == 200

        # EventSource cannot send headers: the token may be a parameter.
        assert http.get("/v1/maps/default/objects?access_token=read-only-0123456789").status == 200
        stream = http.events("/v1/maps/default/events?access_token=read-only-0123456789")
        assert stream.status == 200
        stream.close()
        error_of(http.get("/v1/maps/default/objects?access_token=nope-0123456789abcdef"), 401, "UNAUTHENTICATED")
    finally:
        assert server.stop() == 0
