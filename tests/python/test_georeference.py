"""A map's georeference: set, shown, stored, and a WGS84 export that GDAL
places where the objects are, to a centimetre."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from typing import Dict, List, Tuple

import pytest

import semmap
from support import start_semmapd

A = 6378137.0  # WGS84 semi-major axis, m
E2 = 6.69437999014e-3  # WGS84 first eccentricity squared


def east_north(origin: semmap.Georeference, lon: float, lat: float) -> Tuple[float, float]:
    """Metres east and north of the origin, from the ellipsoid's radii of
    curvature there: independent of PROJ, to about d^2 / R (sub-millimetre
    within the kitchen's few metres)."""
    phi = math.radians(origin.latitude_deg)
    w = math.sqrt(1.0 - E2 * math.sin(phi) ** 2)
    meridian = A * (1.0 - E2) / w**3 + origin.altitude_m
    prime = A / w + origin.altitude_m
    return (math.radians(lon - origin.longitude_deg) * prime * math.cos(phi),
            math.radians(lat - origin.latitude_deg) * meridian)


def map_xy_to_east_north(origin: semmap.Georeference, x: float, y: float) -> Tuple[float, float]:
    h = math.radians(origin.x_axis_heading_deg)  # +x points to compass heading h; +y 90 degrees left of it
    return (x * math.sin(h) - y * math.cos(h), x * math.cos(h) + y * math.sin(h))


def ogrinfo_polygons(path: str) -> Dict[int, List[Tuple[float, float]]]:
    """Each feature's outer ring as GDAL reads the file, by object id."""
    out = subprocess.run(["ogrinfo", "-ro", "-al", "-q", path], check=True, capture_output=True, text=True).stdout
    polygons: Dict[int, List[Tuple[float, float]]] = {}
    object_id = None
    for line in out.splitlines():
        m = re.match(r"\s+id \(Integer\) = (\d+)", line)
        if m:
            object_id = int(m.group(1))
        m = re.match(r"\s+POLYGON \(\((.*)\)\)", line)
        if m:
            ring = m.group(1).split("),(")[0]
            polygons[object_id] = [tuple(float(v) for v in p.split()) for p in ring.split(",")]
    return polygons


@pytest.fixture(scope="module")
def ogrinfo() -> str:
    path = shutil.which("ogrinfo")
    if path is None:
        pytest.fail("ogrinfo (Debian's gdal-bin) is not installed: deploy/install-deps.sh installs it")
    return path


def test_a_georeference_is_set_shown_checked_and_removed(client):
    munich = semmap.Georeference(48.137154, 11.576124, 519.25, 30.5)
    created = client.create_map("geo-set", georeference=munich)
    assert created.georeference == munich
    assert client.map_info("geo-set").georeference == munich
    with pytest.raises(semmap.InvalidArgument, match=r"georeference.latitude_deg must be in \(-90, 90\) \(got 91\)"):
        client.set_georeference(semmap.Georeference(91.0, 0.0), name="geo-set")
    with pytest.raises(semmap.InvalidArgument, match="x_axis_heading_deg"):
        client.create_map("geo-bad", georeference=semmap.Georeference(0.0, 0.0, 0.0, 360.0))
    assert "geo-bad" not in [m.name for m in client.maps()]
    assert client.map_info("geo-set").georeference == munich, "a refused change leaves the map as it was"
    assert client.set_georeference(None, name="geo-set").georeference is None
    local = client.export_geojson("geo-set")
    assert local["frame"] == "map" and "not RFC 7946 WGS84" in local["coordinates_note"]
    with pytest.raises(semmap.InvalidArgument, match="must be a semmap.Georeference"):
        client.create_map("geo-tuple", georeference=(48.1, 11.5))  # type: ignore[arg-type]
    client.delete_map("geo-set")


@pytest.mark.parametrize("origin", [semmap.Georeference(48.137154, 11.576124, 519.25, 30.5),
                                    semmap.Georeference(-33.856784, 151.215297, 4.0, 251.0)],
                         ids=["munich-30deg", "sydney-251deg"])
def test_gdal_finds_the_objects_of_a_wgs84_export_where_they_are(client, sample, ogrinfo, tmp_path, origin):
    name = f"geo-{origin.x_axis_heading_deg:.0f}"
    client.create_map(name, georeference=origin)
    client.ingest(sample, map=name).results()
    local = client.export_geojson(name, local_frame=True)
    exported = client.export_geojson(name)
    assert exported["frame"] == "WGS84" and "RFC 7946" in exported["coordinates_note"]
    assert exported["georeference"] == {"latitude_deg": origin.latitude_deg, "longitude_deg": origin.longitude_deg,
                                        "altitude_m": origin.altitude_m,
                                        "x_axis_heading_deg": origin.x_axis_heading_deg}
    path = tmp_path / "kitchen.geojson"
    path.write_text(json.dumps(exported))

    summary = subprocess.run(["ogrinfo", "-ro", "-so", "-al", str(path)], check=True, capture_output=True,
                             text=True).stdout
    assert 'ID["EPSG",4326]' in summary, "GDAL reads it as WGS84"
    polygons = ogrinfo_polygons(str(path))
    rings = {f["id"]: f["geometry"]["coordinates"][0] for f in local["features"]}
    assert sorted(polygons) == sorted(rings) and len(rings) >= 10
    worst = 0.0
    for object_id, ring in rings.items():
        assert len(polygons[object_id]) == len(ring)
        for (x, y), (lon, lat) in zip(ring, polygons[object_id]):
            e, n = east_north(origin, lon, lat)
            e0, n0 = map_xy_to_east_north(origin, x, y)
            worst = max(worst, math.hypot(e - e0, n - n0))
    assert worst < 0.01, f"a vertex {worst * 100:.2f} cm from where the map has it"
    client.delete_map(name)


def test_a_georeference_survives_a_restart(semmapd_binary, tmp_path):
    db = tmp_path / "geo.db"
    origin = semmap.Georeference(64.146582, -21.942635, 30.0, 90.0)
    first = start_semmapd(semmapd_binary, tmp_path / "first", ["--db", str(db)])
    try:
        with semmap.Client(first.address) as c:
            c.create_map("reykjavik", georeference=origin)
            c.create_map("local")
    finally:
        assert first.stop() == 0
    second = start_semmapd(semmapd_binary, tmp_path / "second", ["--db", str(db)])
    try:
        with semmap.Client(second.address) as c:
            assert c.map_info("reykjavik").georeference == origin
            assert c.map_info("local").georeference is None
    finally:
        assert second.stop() == 0
