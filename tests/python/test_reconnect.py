"""Streams that outlive their server: a reconnecting watch and a
reconnecting subscription (callback form) follow the map across a restart of
semmapd on the same address, resuming after the last version they delivered,
so that together they deliver exactly what the server logged; an idle stream
yields None ticks instead of blocking; a version cut by a dropped connection
is asked for again without doubling its events."""

from __future__ import annotations

import threading
from typing import List, Optional

import grpc

import semmap
from support import start_semmapd, wait_until

SUBSCRIPTION = "near-the-box"


class Gather:
    """Iterates a stream on a thread: its events, and the idle ticks."""

    def __init__(self, stream: semmap.ResumingStream) -> None:
        self.stream = stream
        self.events: List[semmap.ChangeEvent] = []
        self.ticks = 0
        self.error: Optional[BaseException] = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for event in self.stream:
                if event is None:
                    self.ticks += 1
                else:
                    self.events.append(event)
        except BaseException as e:  # noqa: BLE001 - checked by the test
            self.error = e


def until_idle(stream: semmap.ResumingStream) -> list:
    """The stream's events up to its first idle tick."""
    events = []
    with stream:
        for event in stream:
            if event is None:
                return events
            events.append(event)
    return events


def key(e: semmap.ChangeEvent):
    return (e.map_version, e.object_id, e.kind)


def test_reconnecting_streams_follow_the_map_across_a_server_restart(semmapd_binary, tmp_path, sample):
    frames = list(sample)
    half = len(frames) // 2
    server = start_semmapd(semmapd_binary, tmp_path)
    address = server.address
    client = semmap.Client(address)
    try:
        client.create_subscription(SUBSCRIPTION, None, near="Box", within=0.3)
        watch = Gather(client.watch(include_tentative=True, reconnect=True, idle_timeout_s=0.2))
        transitions: List[semmap.SubscriptionEvent] = []
        subscription = client.subscribe(SUBSCRIPTION, callback=transitions.append, reconnect=True)
        wait_until(lambda: watch.ticks > 0, timeout_s=30, what="an idle tick of the watch")
        assert all(r.ok for r in client.ingest(frames[:half], robot_id="replay").results())
        before_restart = client.map_info().map_version
        wait_until(lambda: watch.events and watch.events[-1].map_version == before_restart, timeout_s=30,
                   what="the watch to catch up before the restart")
        assert server.stop() == 0, server.log()

        server = start_semmapd(semmapd_binary, tmp_path, grpc_address=address)  # same database, same address
        with semmap.Client(address) as other:
            # A new channel to the same address may share the first client's
            # connection, still backing off from the stopped server.
            other.wait_for_server(30)
            assert all(r.ok for r in other.ingest(frames[half:], robot_id="replay").results())
            final = other.map_info().map_version
            logged = other.changes(after_version=0, include_tentative=True).events
            stored = until_idle(other.subscribe(SUBSCRIPTION, after_version=0, idle_timeout_s=1.0))
        wait_until(lambda: watch.events and watch.events[-1].map_version == final, timeout_s=60,
                   what="the watch to resume after the restart")
        assert watch.stream.reconnects >= 1
        assert [key(e) for e in watch.events] == [key(e) for e in logged], "every logged event, once, in order"
        assert watch.error is None
        expected = [(e.kind, e.map_version, e.subject.id) for e in stored
                    if e.kind in (semmap.TransitionKind.ENTER, semmap.TransitionKind.EXIT)]
        assert expected, "the sample should give near-the-box transitions"
        wait_until(lambda: len([e for e in transitions if e.kind != semmap.TransitionKind.SYNCED]) == len(expected),
                   timeout_s=60, what="the subscription's transitions")
        assert [(e.kind, e.map_version, e.subject.id) for e in transitions
                if e.kind != semmap.TransitionKind.SYNCED] == expected
        watch.stream.close()
        subscription.close()
        assert subscription.wait(30) and subscription.error is None
        watch.thread.join(30)
        assert not watch.thread.is_alive()
    finally:
        client.close()
        server.stop()


class _Dropped(grpc.RpcError):
    def code(self):
        return grpc.StatusCode.UNAVAILABLE

    def details(self):
        return "connection dropped"


class _FakeCall:
    """What a Watch call yields: the log's events after `after`, dropping
    the connection after `drop_after` of them the first time."""

    def __init__(self, log, after, drop_after):
        self.items = [e for e in log if e.map_version > (after or 0)]
        self.drop_after = drop_after

    def __iter__(self):
        for i, e in enumerate(self.items):
            if self.drop_after is not None and i == self.drop_after:
                raise _Dropped()
            yield e

    def cancel(self):
        pass


def test_a_version_cut_by_a_dropped_connection_is_asked_again_and_nothing_doubles(server):
    def event(version, object_id):
        return semmap.ChangeEvent(semmap.ChangeKind.UPDATED, version, object_id, 1, None, "r", 0.0, 0.0)

    log = [event(1, 1), event(2, 1), event(2, 2), event(2, 3), event(3, 1)]
    calls = []

    def start(after):
        calls.append(after)
        return _FakeCall(log, after, drop_after=2 if len(calls) == 1 else None)  # drops within version 2

    with semmap.Client(server.address) as client:
        stream = semmap.ResumingStream(client, start, lambda e: e, True, 0.5, None)
        got = []
        for e in stream:
            if e is None:
                break
            got.append((e.map_version, e.object_id))
        stream.close()
    assert got == [(1, 1), (2, 1), (2, 2), (2, 3), (3, 1)], got
    assert calls == [None, 1], "resumed after version 1: version 2 may not have come whole"
