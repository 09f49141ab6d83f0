"""Change events: a watcher thread following another robot's frames, replay
after a version, the change log by version and by time, and ending a watch."""

from __future__ import annotations

import datetime
import itertools

import pytest

import semmap
from support import Collector, wait_until


def test_a_watcher_sees_what_another_robots_frames_create(server, sample):
    map_name = "two-robots"
    with semmap.Client(server.address, map=map_name) as client:
        robot_a = client.ingest(sample.iter_frames(0, 6), robot_id="a").results()
        assert all(r.ok for r in robot_a)
        start = client.map_info().map_version

        everything = Collector(client.watch(after_version=start, include_tentative=True))
        chairs = Collector(client.watch(after_version=start, label="chair", include_tentative=True))
        robot_b = client.ingest(sample.iter_frames(6, 14), robot_id="b").results()
        assert all(r.ok for r in robot_b)
        expected = sum(len(r.changes.created) + len(r.changes.updated) + len(r.changes.removed) for r in robot_b)
        created_by_b = {c.id for r in robot_b for c in r.changes.created}
        assert created_by_b, "robot b's frames see objects robot a did not"
        wait_until(lambda: everything.count() >= expected, what=f"{expected} events of robot b's frames")
        events = everything.stop()

        assert len(events) == expected
        assert all(e.robot_id == "b" for e in events)
        assert [e.map_version for e in events] == sorted(e.map_version for e in events)
        assert {e.object_id for e in events if e.kind == semmap.ChangeKind.CREATED} == created_by_b
        for e in events:
            assert e.map_version > start and e.recorded_unix_s > 0
            assert e.object.id == e.object_id and e.object.version == e.object_version
            if e.kind == semmap.ChangeKind.CREATED:
                assert "b" in e.object.robots  # (an update may be a miss: b looked and did not see it)
        by_version = {r.map_version: r for r in robot_b if r.changes}  # a frame without changes keeps the version
        for e in events:
            changes = by_version[e.map_version].changes
            kind = {semmap.ChangeKind.CREATED: changes.created, semmap.ChangeKind.UPDATED: changes.updated,
                    semmap.ChangeKind.REMOVED: changes.removed}[e.kind]
            assert semmap.ObjectChange(e.object_id, e.object_version) in kind

        chair_events = [e for e in events if e.object is not None and e.object.label == "Chair"]
        assert chair_events
        wait_until(lambda: chairs.count() >= len(chair_events), what="the chair watcher's events")
        assert chairs.stop() == chair_events

        # Provenance: which robots saw what.
        objects = client.objects()
        assert any(o.robots == ("a", "b") for o in objects), [o.robots for o in objects]
        for o in objects:
            assert sum(s.observations for s in o.seen_by) == o.total_observations, o
        assert {o.id for o in client.objects(seen_by="b")} == {o.id for o in objects if "b" in o.robots}
        assert {o.id for o in client.objects(seen_by="a")} == {o.id for o in objects if "a" in o.robots}
        info = client.map_info()
        assert [(r.robot_id, r.frames_applied, r.frames_rejected) for r in info.robots] == [("a", 6, 0), ("b", 8, 0)]
        assert info.robots[1].last_frame_timestamp_s == pytest.approx(sample.frames[13].index / sample.fps)

        # The change log holds the same events.
        log = client.changes(after_version=start, include_tentative=True)
        assert list(log) == events and log.map_version == info.map_version
        page = client.changes(after_version=start, limit=2, include_tentative=True)
        whole_versions = [e for e in events if e.map_version <= events[1].map_version]
        assert list(page) == whole_versions, "a page ends after the version of its limit's last event"
        assert list(client.changes(after_version=start, label="chair", include_tentative=True)) == chair_events


def test_the_confirmed_maps_events_build_what_objects_returns(sample_client):
    every = list(sample_client.changes(after_version=0, include_tentative=True))
    confirmed = list(sample_client.changes(after_version=0))
    assert len(confirmed) < len(every), "the sample leaves some objects tentative: the test needs them"
    shown = {}
    for e in confirmed:
        assert e.object is not None and e.object.confirmed, e
        if e.kind == semmap.ChangeKind.CREATED:
            assert e.object_id not in shown, "created once"
            assert e.confirms, "the change that confirmed it"
        else:
            assert e.object_id in shown, "every update or removal follows its creation"
        if e.kind == semmap.ChangeKind.REMOVED:
            del shown[e.object_id]
        else:
            shown[e.object_id] = e.object
    assert set(shown) == {o.id for o in sample_client.objects()}
    assert any(e.confirms and e.kind == semmap.ChangeKind.UPDATED for e in every), "an update confirmed an object"
    with sample_client.watch(after_version=0) as watch:
        assert list(itertools.islice(watch, len(confirmed))) == confirmed


def test_paging_through_changes_gives_exactly_the_unpaged_events(sample_client):
    unpaged = sample_client.changes(after_version=0, include_tentative=True)
    assert not unpaged.truncated and unpaged.resume_after_version == unpaged.map_version
    paged, after, pages = [], 0, 0
    while True:
        page = sample_client.changes(after_version=after, limit=3, include_tentative=True)
        paged.extend(page)
        pages += 1
        if not page.truncated:
            break
        assert page.resume_after_version > after
        assert all(e.map_version <= page.resume_after_version for e in page)
        after = page.resume_after_version
    assert paged == list(unpaged)
    assert pages > 1
    last_change = {e.object_id: e.map_version for e in unpaged if e.kind != semmap.ChangeKind.REMOVED}
    for o in sample_client.objects(include_tentative=True):
        assert o.last_changed_map_version == last_change[o.id], o


def test_changes_after_a_time(server, sample):
    with semmap.Client(server.address, map="by-time") as client:
        for first in (0, 3):
            assert all(r.ok for r in client.ingest(sample.iter_frames(first, first + 3)))
        full = list(client.changes(after_version=0))
        times = sorted({e.recorded_unix_s for e in full})
        assert len(times) >= 2
        middle = (times[len(times) // 2 - 1] + times[len(times) // 2]) / 2
        later = [e for e in full if e.recorded_unix_s > middle]
        assert later and len(later) < len(full)
        assert list(client.changes(after_time=middle)) == later
        as_datetime = datetime.datetime.fromtimestamp(middle, tz=datetime.timezone.utc)
        assert list(client.changes(after_time=as_datetime)) == later
        with pytest.raises(semmap.InvalidArgument, match="exactly one"):
            client.changes()
        with pytest.raises(semmap.InvalidArgument, match="exactly one"):
            client.changes(after_version=0, after_time=middle)


def test_a_watch_from_a_version_replays_the_history_first(sample_client):
    history = list(sample_client.changes(after_version=0))
    assert history
    with sample_client.watch(after_version=0) as watch:
        replayed = list(itertools.islice(watch, len(history)))
    assert replayed == history
    last = history[len(history) // 2].map_version
    with sample_client.watch(after_version=last) as watch:
        first = next(watch)
    assert first == next(e for e in history if e.map_version > last)


def test_closing_the_client_ends_a_watch_on_another_thread(server, sample_map):
    client = semmap.Client(server.address, map=sample_map.map)
    collector = Collector(client.watch())
    client.close()
    collector.thread.join(timeout=30)
    assert not collector.thread.is_alive()
    assert collector.error is None and collector.events == []
    with pytest.raises(semmap.FailedPrecondition, match="closed"):
        client.watch()


def test_deleting_the_map_ends_its_watchers_with_not_found(client):
    client.create_map("doomed")
    collector = Collector(client.watch(map="doomed"))
    client.delete_map("doomed")
    collector.thread.join(timeout=30)
    assert not collector.thread.is_alive()
    assert isinstance(collector.error, semmap.NotFound), collector.error
