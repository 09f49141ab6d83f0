"""Map management, export and backup."""

from __future__ import annotations

import semmap
from support import start_semmapd


def test_create_list_inspect_and_delete_a_map(client):
    created = client.create_map("fresh.map-1")
    assert (created.name, created.object_count, created.frames_applied, created.map_version) == ("fresh.map-1", 0, 0, 0)
    assert created.robots == ()
    names = [m.name for m in client.maps()]
    assert "fresh.map-1" in names and names == sorted(names)
    assert client.map_info("fresh.map-1") == created
    client.delete_map("fresh.map-1")
    assert "fresh.map-1" not in [m.name for m in client.maps()]


def test_map_info_counts_each_robots_frames(sample_client, sample, sample_map):
    info = sample_client.map_info()
    assert info.name == sample_map.map
    assert info.frames_applied == len(sample) and info.frames_rejected == 0
    assert info.map_version == sample_map.results[-1].map_version
    assert info.last_frame_timestamp_s == sample.frames[-1].index / sample.fps
    assert info.queue_depth == 0
    (robot,) = info.robots
    assert (robot.robot_id, robot.frames_applied, robot.frames_rejected) == ("replay", len(sample), 0)
    assert robot.last_frame_unix_s == info.last_update_unix_s > 0
    assert info in sample_client.maps()


def test_export_geojson_has_one_feature_per_object(sample_client):
    objects = {o.id: o for o in sample_client.objects()}
    exported = sample_client.export_geojson()
    assert exported["type"] == "FeatureCollection"
    assert "not RFC 7946 WGS84" in exported["coordinates_note"], "a local frame says so"
    features = exported["features"]
    assert sorted(f["properties"]["id"] for f in features) == sorted(objects)
    assert all(f["id"] == f["properties"]["id"] for f in features), "the object id is the Feature id"
    for f in features:
        o = objects[f["properties"]["id"]]
        assert f["properties"]["label"] == o.label
        assert f["geometry"]["type"] == "Polygon"
        ring = f["geometry"]["coordinates"][0]
        assert [tuple(p) for p in ring[: len(o.footprint)]] == [tuple(v) for v in o.footprint]


def test_a_backup_is_a_database_that_semmapd_serves(sample_client, sample_map, semmapd_binary, tmp_path):
    path = tmp_path / "backup.db"
    size = sample_client.backup(path)
    assert size == path.stat().st_size > 0
    assert path.read_bytes()[:16] == b"SQLite format 3\0"
    restored = start_semmapd(semmapd_binary, tmp_path / "restored", ["--db", str(path)])
    try:
        with semmap.Client(restored.address, map=sample_map.map) as copy:
            assert copy.objects() == sample_client.objects()
    finally:
        assert restored.stop() == 0
