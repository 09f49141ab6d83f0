"""Streaming frames from Python: the bundled sample, synthetic frames in every
depth encoding, a bad frame in the middle of a stream, a failing producer."""

from __future__ import annotations

import array
import math
from typing import Any, Dict

import grpc
import pytest

import semmap
from support import SCENE_INTRINSICS, Scene, box_on_floor, detection_of, look_at

BOX = box_on_floor(2.0, 0.3, (0.3, 0.3, 0.3))
SCENE = Scene((-1.0, -3.0), (5.0, 3.0), [BOX])
SHAPE_TOLERANCE_M = 0.05  # footprints come from 2 cm voxels of partial views


def scene_frame(eye_y: float, encoding: str, sequence: int) -> semmap.Frame:
    """The box seen from (0, eye_y, 1 m), depth in the given encoding."""
    T = look_at((0.0, eye_y, 1.0), (BOX.center[0], BOX.center[1], 0.15))
    k = SCENE_INTRINSICS
    detections = [detection_of("Box", k, T, BOX)]
    geometry: Dict[str, Any]
    if encoding == "uint16_mm":
        geometry = {"depth": semmap.Depth.uint16_mm(array.array("H", SCENE.render_depth_mm(k, T)).tobytes())}
    elif encoding == "float32_m":
        geometry = {"depth": semmap.Depth.float32_m(SCENE.render_depth_m(k, T))}
    elif encoding in ("numpy_uint16", "numpy_float32"):
        numpy = pytest.importorskip("numpy", reason="numpy is optional; without it there are no arrays to send")
        if encoding == "numpy_uint16":
            image = numpy.array(SCENE.render_depth_mm(k, T), dtype=numpy.uint16)
        else:
            image = numpy.array(SCENE.render_depth_m(k, T), dtype=numpy.float32)
        geometry = {"depth": image.reshape(k.height, k.width)}
    elif encoding == "cloud":
        geometry = {"cloud_xyz": SCENE.render_cloud(k, T)}
    else:
        raise AssertionError(encoding)
    return semmap.Frame(k, T, detections=detections, sequence=sequence, timestamp_s=0.1 * sequence, **geometry)


def test_the_bundled_sample_streamed_from_python_builds_the_map(server, sample, sample_map):
    results = sample_map.results
    assert len(results) == len(sample)
    assert [r.sequence for r in results] == [f.index for f in sample.frames]
    for r in results:
        assert r.ok, f"frame {r.sequence}: {r.code.name}: {r.message}"
        assert r.error is None
        assert r.map == sample_map.map and r.robot_id == "replay"
        assert r.durable  # the server has a database
        assert r.timings.total_ms > 0 and r.timings.decode_ms > 0  # the PNG was decoded on the server
    # The map version counts frames that changed something.
    versions = [r.map_version for r in results]
    for previous, r in zip(results, results[1:]):
        assert r.map_version == previous.map_version + (1 if r.changes else 0), r.sequence

    created = {c.id for r in results for c in r.changes.created}
    removed = {c.id for r in results for c in r.changes.removed}
    with semmap.Client(server.address, map=sample_map.map) as client:
        objects = client.objects(include_tentative=True)
        assert {o.id for o in objects} == created - removed
        confirmed = client.objects()
        assert {o.id for o in confirmed} == {o.id for o in objects if o.confirmed}
        assert objects.map_version == versions[-1]
        labels = {o.label for o in objects}
        assert {"Table", "Chair", "Mug", "Box"} <= labels
        info = client.map_info()
        assert info.frames_applied == len(sample) and info.object_count == len(objects)


@pytest.mark.parametrize(
    "encodings",
    [("uint16_mm", "float32_m", "cloud"), ("numpy_uint16", "numpy_float32")],
    ids=["bytes-and-lists", "numpy"],
)
def test_every_depth_encoding_observes_the_synthetic_box(client, encodings):
    frames = [scene_frame(-0.15 + 0.1 * i, e, i) for i, e in enumerate(encodings)]
    map_name = "synthetic-" + encodings[0]
    results = {r.sequence: r for r in client.ingest(frames, map=map_name, robot_id="sim")}
    assert sorted(results) == list(range(len(encodings)))
    for i, encoding in enumerate(encodings):
        assert results[i].ok, f"{encoding}: {results[i].message}"
        assert results[i].observations == 1, encoding
    assert [c.id for c in results[0].changes.created] == [1]
    assert all(c.id == 1 for i in range(1, len(encodings)) for c in results[i].changes.updated)

    (box,) = client.objects(map=map_name, include_tentative=True)  # two frames do not confirm it
    assert box.label == "Box" and box.total_observations == len(encodings)
    assert box.robots == ("sim",)
    assert math.dist(box.obb.center, BOX.center[:2]) < SHAPE_TOLERANCE_M
    assert box.z_range.max_m == pytest.approx(BOX.size[2], abs=SHAPE_TOLERANCE_M)
    half = BOX.size[0] / 2 + SHAPE_TOLERANCE_M
    for v in box.footprint:
        assert abs(v.x - BOX.center[0]) <= half and abs(v.y - BOX.center[1]) <= half, v


def test_a_bad_frame_gets_an_error_result_and_the_next_frame_applies(client, sample):
    good = sample.frame(0)
    bad = semmap.Frame(
        sample.intrinsics, good.t_map_camera, depth=semmap.Depth.uint16_mm(bytes(1000)), sequence=999
    )
    after = sample.frame(1)
    results = {r.sequence: r for r in client.ingest([good, bad, after], map="bad-frame", robot_id="r1")}
    assert sorted(results) == [good.sequence, after.sequence, 999]

    refused = results[999]
    assert not refused.ok
    assert refused.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "frame 999" in refused.message and "depth.uint16_mm has 1000 bytes" in refused.message
    assert "640x480" in refused.message
    assert isinstance(refused.error, semmap.InvalidArgument) and refused.error.message == refused.message
    with pytest.raises(semmap.InvalidArgument, match="1000 bytes"):
        refused.raise_for_status()
    assert not refused.changes

    assert results[good.sequence].ok and results[after.sequence].ok
    assert results[after.sequence].map_version == results[good.sequence].map_version + 1
    assert results[after.sequence].changes  # it was applied to the map
    info = client.map_info("bad-frame")
    assert (info.frames_applied, info.frames_rejected) == (2, 1)
    assert [(r.robot_id, r.frames_applied, r.frames_rejected) for r in info.robots] == [("r1", 2, 1)]


def test_results_stream_while_frames_are_produced_and_a_failing_producer_raises_at_the_end(client):
    produced = []

    def detector():
        for i in range(3):
            produced.append(i)
            yield scene_frame(0.0, "uint16_mm", i)
        raise RuntimeError("camera unplugged")

    stream = client.ingest(detector(), map="producer", window=1)
    first = next(stream)
    assert first.ok and first.sequence == 0
    # With a window of one, the next frame is only produced once this answer was taken.
    assert produced[-1] <= 1
    rest = []
    with pytest.raises(RuntimeError, match="camera unplugged"):
        for r in stream:
            rest.append(r)
    assert [r.sequence for r in rest] == [1, 2] and all(r.ok for r in rest)
    assert client.map_info("producer").frames_applied == 3


def test_frames_take_the_streams_robot_and_map_unless_they_name_their_own(client):
    own = scene_frame(0.0, "uint16_mm", 0)
    own.robot_id, own.map = "arm", "own-map"
    results = {r.sequence: r for r in client.ingest([own, scene_frame(0.1, "uint16_mm", 1)],
                                                     robot_id="base", map="stream-map")}
    assert (results[0].robot_id, results[0].map) == ("arm", "own-map")
    assert (results[1].robot_id, results[1].map) == ("base", "stream-map")
    assert [r.robot_id for r in client.map_info("own-map").robots] == ["arm"]
    assert [r.robot_id for r in client.map_info("stream-map").robots] == ["base"]


def test_frames_without_a_sequence_are_numbered_by_position(client):
    frames = [scene_frame(0.0, "uint16_mm", 0), scene_frame(0.1, "uint16_mm", 0)]
    for f in frames:
        f.sequence = None
    assert sorted(r.sequence for r in client.ingest(frames, map="numbered")) == [0, 1]


def test_frame_arguments_are_checked_before_anything_is_sent():
    k = SCENE_INTRINSICS
    identity = [[1.0 if r == c else 0.0 for c in range(4)] for r in range(4)]
    with pytest.raises(semmap.InvalidArgument, match="not both"):
        semmap.Frame(k, identity, depth=semmap.Depth.uint16_mm(b"\0\0"), cloud_xyz=b"\0" * 12)
    with pytest.raises(semmap.InvalidArgument, match="ambiguous"):
        semmap.Frame(k, identity, depth=b"\0" * (2 * k.width * k.height))
    with pytest.raises(semmap.InvalidArgument, match="box"):
        semmap.Detection("Mug", 0.9, box=(1, 2, 3))
    frame = semmap.Frame(k, identity, depth=b"\x89PNG\r\n\x1a\n rest of a PNG")
    assert frame.depth.encoding == "png_uint16_mm"
    assert frame.t_map_camera == tuple(v for row in identity for v in row)


def test_closing_the_client_cancels_an_open_ingest(server):
    def endless():
        sequence = 0
        while True:
            yield scene_frame(0.0, "uint16_mm", sequence)
            sequence += 1

    client = semmap.Client(server.address, map="endless")
    stream = client.ingest(endless(), window=2)
    assert next(stream).ok
    client.close()
    with pytest.raises(semmap.Cancelled, match="the client was closed"):
        for _ in stream:
            pass


def test_closing_an_ingest_stream_ends_it(client):
    frames = [scene_frame(0.1 * i, "uint16_mm", i) for i in range(4)]
    with client.ingest(frames, map="closed-early", window=1) as stream:
        assert next(stream).sequence == 0
    assert list(stream) == []
    assert client.map_info("closed-early").frames_applied >= 1
