"""Queries on the sample map ingested from Python: every answer is checked
against the objects' own geometry rather than against fixed ids."""

from __future__ import annotations

import math

import pytest

import semmap
from support import distance_to_footprint, point_in_polygon

CUP_LABELS = {"Mug", "Coffee cup", "Cup"}  # the server's synonyms of "cup"


def test_objects_by_label_likelihood_and_limit(sample_client):
    everything = sample_client.objects()
    assert [o.id for o in everything] == sorted(o.id for o in everything)

    cups = sample_client.objects(label="cup")
    assert cups and {o.label for o in cups} <= CUP_LABELS
    assert [o.id for o in cups] == [o.id for o in everything if o.label in CUP_LABELS]
    several = sample_client.objects(label=["cup", "chair"])
    assert {o.id for o in several} == {o.id for o in everything if o.label in CUP_LABELS | {"Chair"}}

    with_tentative = sample_client.objects(include_tentative=True)
    assert [o.id for o in everything] == [o.id for o in with_tentative if o.confirmed]
    assert len(everything) < len(with_tentative)  # the sample has objects seen too few times
    values = sorted(o.likelihood.value for o in with_tentative)
    threshold = (values[0] + values[-1]) / 2  # between the least and the most likely: some, not all
    likely = sample_client.objects(min_likelihood=threshold, include_tentative=True)
    assert [o.id for o in likely] == [o.id for o in with_tentative if o.likelihood.value >= threshold]
    assert 0 < len(likely) < len(with_tentative)

    first = sample_client.objects(limit=3)
    assert [o.id for o in first] == [o.id for o in everything[:3]]
    assert sample_client.objects(ids=[everything[1].id, everything[0].id]) == everything[:2]


def test_objects_carry_their_shapes_likelihood_and_provenance(sample_client):
    for o in sample_client.objects():
        assert o.footprint is not None and len(o.footprint) >= 3 and o.footprint.area_m2 > 0
        assert point_in_polygon(o.centroid_2d, o.footprint)
        assert o.obb.length_m >= o.obb.width_m > 0
        assert o.z_range.min_m <= o.centroid_3d.z <= o.z_range.max_m
        assert o.likelihood.hits + o.likelihood.misses == len(o.likelihood.window)
        assert o.likelihood.hits == sum(o.likelihood.window)
        assert 0.0 <= o.likelihood.value <= 1.0
        assert o.robots == ("replay",)
        (sighting,) = o.seen_by
        assert sighting.robot_id == "replay" and sighting.observations == o.total_observations
        assert o.first_seen_s <= sighting.first_seen_s <= sighting.last_seen_s <= o.last_seen_s
        assert o.label in o.label_scores and o.version >= 1
        assert o.cloud is None  # only on request


def test_objects_in_a_region(sample_client):
    everything = sample_client.objects()
    (table,) = sample_client.objects(label="table", min_likelihood=0.5)
    inside = sample_client.objects(region=table.footprint)
    assert {o.id for o in inside} == {o.id for o in everything if point_in_polygon(o.centroid_2d, table.footprint)}
    assert table.id in {o.id for o in inside} and len(inside) > 1

    x, y = table.centroid_2d
    box = semmap.Box((x - 0.5, y - 0.3), (x + 0.5, y + 0.3))
    in_box = sample_client.objects(region=box)
    assert {o.id for o in in_box} == {
        o.id for o in everything if x - 0.5 <= o.centroid_2d.x <= x + 0.5 and y - 0.3 <= o.centroid_2d.y <= y + 0.3
    }
    circle = semmap.Circle((x, y), 0.6)
    in_circle = sample_client.objects(region=circle)
    assert {o.id for o in in_circle} == {o.id for o in everything if math.dist(o.centroid_2d, (x, y)) <= 0.6}
    assert in_circle and len(in_circle) < len(everything)


def test_a_region_tests_the_centroid_or_the_whole_footprint(sample_client):
    everything = sample_client.objects()
    (table,) = sample_client.objects(label="table", min_likelihood=0.5)
    x, y = table.centroid_2d
    box = semmap.Box((x - 0.5, y - 0.3), (x + 0.5, y + 0.3))

    def inside(p):
        return x - 0.5 <= p.x <= x + 0.5 and y - 0.3 <= p.y <= y + 0.3

    within = {o.id for o in sample_client.objects(region=box, region_test="within")}
    assert within == {o.id for o in everything if all(inside(p) for p in o.footprint)}
    touching = {o.id for o in sample_client.objects(region=box, region_test="intersects")}
    by_centroid = {o.id for o in sample_client.objects(region=box)}
    assert within <= by_centroid <= touching
    assert table.id in touching and table.id not in within, "the table reaches beyond the box"
    with pytest.raises(semmap.InvalidArgument, match="region_test"):
        sample_client.objects(region=box, region_test="inside")
    with pytest.raises(semmap.InvalidArgument, match="region_test needs a region"):
        sample_client.objects(region_test="within")


def test_objects_seen_by_a_robot(sample_client):
    assert len(sample_client.objects(seen_by="replay")) == len(sample_client.objects())
    assert sample_client.objects(seen_by="nobody") == []


def test_get_an_object_with_chosen_representations(sample_client):
    mug = sample_client.objects(label="Mug", min_likelihood=0.5)[0]
    assert sample_client.get(mug.id) == mug

    only_polygon = sample_client.get(mug.id, representations=[semmap.Representation.POLYGON])
    assert only_polygon.footprint == mug.footprint
    assert only_polygon.obb is None and only_polygon.likelihood is None and only_polygon.z_range is None
    assert sample_client.get(mug.id, representations=["likelihood"]).likelihood == mug.likelihood

    with_cloud = sample_client.get(mug, cloud=True)
    assert with_cloud.footprint == mug.footprint
    points = with_cloud.cloud.points()
    assert len(points) == with_cloud.cloud.point_count == mug.point_count
    for p in points:
        assert mug.z_range.min_m - 1e-4 <= p.z <= mug.z_range.max_m + 1e-4
    mean_z = sum(p.z for p in points) / len(points)
    assert mean_z == pytest.approx(mug.centroid_3d.z, abs=1e-3)


def test_nearest_objects_to_a_point(sample_client):
    x, y = 1.0, 2.0
    chairs = sample_client.nearest("chair", x=x, y=y, k=3)
    assert len(chairs) == 3 and {n.object.label for n in chairs} == {"Chair"}
    for n in chairs:
        assert n.distance_m == pytest.approx(distance_to_footprint((x, y), n.object.footprint), abs=1e-6)
    assert [n.distance_m for n in chairs] == sorted(n.distance_m for n in chairs)
    every_chair = sample_client.objects(label="chair")
    nearest_three = sorted(every_chair, key=lambda o: (distance_to_footprint((x, y), o.footprint), o.id))[:3]
    assert [n.object.id for n in chairs] == [o.id for o in nearest_three]

    anything = sample_client.nearest(x=x, y=y)
    assert len(anything) == 1


def test_near_pairs(sample_client):
    pairs = sample_client.near("cup", to="box", within=0.5)
    assert pairs, "the sample's mug next to the box"
    assert [p.distance_m for p in pairs] == sorted(p.distance_m for p in pairs)
    for p in pairs:
        assert p.subject.label in CUP_LABELS and p.reference.label == "Box"
        assert 0.0 <= p.distance_m <= 0.5
    best = pairs[0]
    # Sides given as an Object, as an id and as a Filter agree.
    assert sample_client.near(best.subject, to=best.reference.id, within=0.5)[0] == best
    assert sample_client.near(semmap.Filter(labels=["cup"]), to=semmap.Filter(ids=[best.reference.id]), within=0.5)
    assert sample_client.near("cup", to="box", within=0.5, limit=1) == pairs[:1]
    assert sample_client.near("cup", to="box", within=0.1) == [p for p in pairs if p.distance_m <= 0.1]


def test_on_pairs(sample_client):
    on_table = sample_client.on(support="table")
    assert on_table
    for p in on_table:
        assert p.reference.label == "Table"
        assert point_in_polygon(p.subject.centroid_2d, p.reference.footprint), p.subject.id
        assert p.distance_m == pytest.approx(abs(p.subject.z_range.min_m - p.reference.z_range.max_m), abs=1e-6)
    keys = [(p.subject.id, p.reference.id) for p in on_table]
    assert keys == sorted(keys)
    table_id = on_table[0].reference.id
    by_id = sample_client.on(support=table_id)
    assert [(p.subject.id, p.distance_m) for p in by_id] == [
        (p.subject.id, p.distance_m) for p in on_table if p.reference.id == table_id
    ]
    subject = on_table[0].subject
    assert [p.subject.id for p in sample_client.on(subject.label, support="Table")] == [
        p.subject.id for p in on_table if p.subject.label == subject.label
    ]


def test_a_results_map_version_is_the_maps(sample_client, sample_map):
    version = sample_map.results[-1].map_version
    assert sample_client.objects().map_version == version
    assert sample_client.nearest(x=0, y=0).map_version == version
    assert sample_client.near("cup", to="box", within=0.5).map_version == version
    assert sample_client.on(support="table").map_version == version
