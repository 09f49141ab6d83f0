"""Standing queries from Python and over Server-Sent Events, on the bundled
redkitchen sample: "Mug on Table" and "anything within 0.3 m of the Box".
The frames go in one at a time and on() / near() are asked after each; the
ENTER / EXIT events of the iterator (closed after a third and resumed), of the
callback form and of the SSE stream equal the differences of those answers."""

from __future__ import annotations

import http.client
import json
import socket
import threading
from typing import Dict, List, Set, Tuple

import pytest

import semmap
from support import Collector, start_semmapd, wait_until

Key = Tuple[int, int]
Event = Tuple[str, int, int, int]  # kind, map version, subject id, reference id


def pairs_of(results: semmap.Results[semmap.Pair]) -> Set[Key]:
    return {(p.subject.id, p.reference.id) for p in results}


def differences(before: Set[Key], now: Set[Key], version: int) -> List[Event]:
    """As the server orders a frame's transitions: exits, then enters, each ascending."""
    exits = [("exit", version, a, b) for a, b in sorted(before - now)]
    enters = [("enter", version, a, b) for a, b in sorted(now - before)]
    return exits + enters


def as_events(events: List[semmap.SubscriptionEvent]) -> List[Event]:
    return [(e.kind.value, e.map_version, e.subject.id, e.reference.id)
            for e in events if e.kind in (semmap.TransitionKind.ENTER, semmap.TransitionKind.EXIT)]


class Follower(Collector):
    """A subscription's events, gathered on a thread."""

    def transitions(self) -> List[Event]:
        return as_events(self.snapshot())


class SseReader:
    """Reads a subscription's Server-Sent Events on a thread."""

    def __init__(self, http_address: str, path: str) -> None:
        host, port = http_address.rsplit(":", 1)
        self.connection = http.client.HTTPConnection(host, int(port), timeout=60)
        self.connection.request("GET", path)
        # The response owns the socket from here on (the server closes the
        # connection after the stream): keep it to hang up.
        self.socket = self.connection.sock
        self.response = self.connection.getresponse()
        assert self.response.status == 200, self.response.read()
        assert self.response.getheader("Content-Type") == "text/event-stream"
        self.events: List[Tuple[str, str, Dict[str, object]]] = []  # name, id, data
        self._lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        name, event_id, data = "", "", ""
        try:
            for raw in self.response:
                line = raw.decode().rstrip("\n")
                if line.startswith("event: "):
                    name = line[len("event: "):]
                elif line.startswith("id: "):
                    event_id = line[len("id: "):]
                elif line.startswith("data: "):
                    data = line[len("data: "):]
                elif line == "" and data:
                    with self._lock:
                        self.events.append((name, event_id, json.loads(data)))
                    name, event_id, data = "", "", ""
        except (OSError, ValueError):
            pass  # hung up by the test

    def transitions(self) -> List[Event]:
        with self._lock:
            return [(name, int(d["map_version"]), int(d["subject"]["id"]), int(d.get("reference", {}).get("id", 0)))
                    for name, _, d in self.events if name in ("enter", "exit")]

    def close(self) -> None:
        self.socket.shutdown(socket.SHUT_RDWR)  # ends the reading thread's blocking read
        self.thread.join(timeout=30)
        assert not self.thread.is_alive(), "the SSE reader did not end"
        self.response.close()


QUERIES = {
    "mug-on-table": dict(subject="Mug", on="Table"),
    "near-the-box": dict(subject=None, near="Box", within=0.3),
}


def ask(client: semmap.Client, name: str) -> semmap.Results[semmap.Pair]:
    if name == "mug-on-table":
        return client.on("Mug", support="Table")
    return client.near(None, to="Box", within=0.3)


def test_events_equal_on_and_near_after_every_frame_over_python_and_sse(server, sample):
    map_name = "subscribed"
    with semmap.Client(server.address, map=map_name) as client:
        client.create_map(map_name)
        for name, args in QUERIES.items():
            created = client.create_subscription(name, **args)
            assert created.name == name and created.created_map_version == 0 and created.match_count == 0
            assert client.create_subscription(name, **args) == client.subscription(name), "the same query again"
        assert [s.name for s in client.subscriptions()] == sorted(QUERIES)
        assert client.subscription("mug-on-table").query.relation == semmap.Relation.ON
        assert client.subscription("near-the-box").query.within_m == pytest.approx(0.3)

        iterators = {name: Follower(client.subscribe(name)) for name in QUERIES}
        callbacks: Dict[str, List[semmap.SubscriptionEvent]] = {name: [] for name in QUERIES}
        callback_streams = {name: client.subscribe(name, callback=callbacks[name].append) for name in QUERIES}
        sse = {name: SseReader(server.http_address, f"/v1/maps/{map_name}/subscriptions/{name}/events")
               for name in QUERIES}

        expected: Dict[str, List[Event]] = {name: [] for name in QUERIES}
        held: Dict[str, Set[Key]] = {name: set() for name in QUERIES}
        frames = list(sample)
        reconnect_after = len(frames) // 3  # the sample's events lie in its first half
        received: Dict[str, List[Event]] = {}
        resume_after: Dict[str, int] = {}
        for i, frame in enumerate(frames):
            [result] = client.ingest([frame], robot_id="replay").results()
            assert result.ok, result.message
            for name in QUERIES:
                answer = ask(client, name)
                assert answer.map_version == result.map_version, "nothing else writes to this map"
                now = pairs_of(answer)
                expected[name] += differences(held[name], now, answer.map_version)
                held[name] = now
            if i + 1 == reconnect_after:  # the iterators reconnect
                for name, follower in iterators.items():
                    wait_until(lambda: len(follower.transitions()) == len(expected[name]), timeout_s=30,
                               what=f"{name}'s events before the reconnect")
                    events = follower.stop()
                    assert events[0].kind == semmap.TransitionKind.SYNCED and events[0].map_version == 0
                    received[name] = as_events(events)
                    resume_after[name] = max(e.map_version for e in events)
                iterators = {name: Follower(client.subscribe(name, after_version=resume_after[name]))
                             for name in QUERIES}

        after = [e for name in QUERIES for e in expected[name][len(received[name]):]]
        assert after and len(after) < sum(len(e) for e in expected.values()), \
            f"the sample should give events before and after the reconnect: {expected}"
        for name in QUERIES:
            wait_until(lambda: len(received[name]) + len(iterators[name].transitions()) == len(expected[name]),
                       timeout_s=30, what=f"{name}'s events after the reconnect")
            assert received[name] + as_events(iterators[name].stop()) == expected[name], name
            wait_until(lambda: len(as_events(callbacks[name])) == len(expected[name]), timeout_s=30,
                       what=f"{name}'s callback events")
            callback_streams[name].close()
            assert callback_streams[name].wait(30) and callback_streams[name].error is None
            assert as_events(callbacks[name]) == expected[name], name
            wait_until(lambda: len(sse[name].transitions()) == len(expected[name]), timeout_s=30,
                       what=f"{name}'s Server-Sent Events")
            assert sse[name].transitions() == expected[name], name
            sse[name].close()
            first_name, first_id, first = sse[name].events[0]
            assert (first_name, first_id, first["kind"]) == ("synced", "0", "SYNCED")

        # A new stream with inside=True starts from what satisfies each query now.
        for name in QUERIES:
            with client.subscribe(name, inside=True) as stream:
                inside: Set[Key] = set()
                for event in stream:
                    if event.kind == semmap.TransitionKind.SYNCED:
                        assert event.map_version == client.map_info().map_version
                        break
                    assert event.kind == semmap.TransitionKind.INSIDE
                    inside.add((event.subject.id, event.reference.id))
            assert inside == held[name], name
            assert client.subscription(name).match_count == len(held[name])


def test_subscription_errors_are_clear(server, client):
    map_name = "subscription-errors"
    client.create_map(map_name)
    client.create_subscription("mugs", "Mug", map=map_name)
    with pytest.raises(semmap.AlreadyExists, match="another query"):
        client.create_subscription("mugs", "Chair", map=map_name)
    with pytest.raises(semmap.InvalidArgument, match="subscription name"):
        client.create_subscription("no spaces", "Mug", map=map_name)
    with pytest.raises(semmap.InvalidArgument, match="within"):
        client.create_subscription("near", "Mug", near="Table", map=map_name)
    with pytest.raises(semmap.InvalidArgument, match="within_m"):
        client.create_subscription("near", "Mug", near="Table", within=-1.0, map=map_name)
    with pytest.raises(semmap.NotFound, match="no subscription 'nope'"):
        next(iter(client.subscribe("nope", map=map_name)))
    with pytest.raises(semmap.OutOfRange, match="in the future"):
        next(iter(client.subscribe("mugs", after_version=99, map=map_name)))
    for reconnect in (False, True):  # the same answer whether the stream reconnects or not
        with pytest.raises(semmap.InvalidArgument, match="inside is for a new stream"):
            client.subscribe("mugs", after_version=0, inside=True, reconnect=reconnect, map=map_name)

    # Deleting a subscription ends its streams with NotFound.
    stream = client.subscribe("mugs", map=map_name)
    assert next(stream).kind == semmap.TransitionKind.SYNCED
    client.delete_subscription("mugs", map=map_name)
    with pytest.raises(semmap.NotFound, match="deleted"):
        next(stream)
    assert client.subscriptions(map=map_name) == []
    with pytest.raises(semmap.NotFound):
        client.delete_subscription("mugs", map=map_name)


def test_a_subscriber_resumes_after_a_server_restart_over_python_and_sse(semmapd_binary, tmp_path, sample):
    """Frames replayed while nobody listens and across a restart of semmapd:
    resumed after the last version seen, Python and SSE (Last-Event-ID, as a
    browser reconnects) get exactly the transitions they missed."""
    frames = list(sample)
    name = "near-the-box"
    server = start_semmapd(semmapd_binary, tmp_path)
    try:
        with semmap.Client(server.address) as client:
            client.create_subscription(name, **QUERIES[name])
            held: Set[Key] = set()
            expected: List[Event] = []

            def replay(part: List[semmap.Frame], c: semmap.Client) -> None:
                nonlocal held
                for frame in part:
                    [result] = c.ingest([frame], robot_id="replay").results()
                    assert result.ok, result.message
                    answer = ask(c, name)
                    now = pairs_of(answer)
                    expected.extend(differences(held, now, answer.map_version))
                    held = now

            half = len(frames) // 2
            replay(frames[:half], client)
            seen = len(expected)
            last_seen = client.map_info().map_version
            replay(frames[half:], client)  # nobody listens
            assert 0 < seen < len(expected), f"both halves should have transitions: {expected}"
    finally:
        assert server.stop() == 0, server.log()

    server = start_semmapd(semmapd_binary, tmp_path)  # the same database
    try:
        with semmap.Client(server.address) as client:
            missed = expected[seen:]
            follower = Follower(client.subscribe(name, after_version=last_seen))
            wait_until(lambda: len(follower.transitions()) == len(missed), timeout_s=30, what="the missed events")
            assert as_events(follower.stop()) == missed
            host, port = server.http_address.rsplit(":", 1)
            connection = http.client.HTTPConnection(host, int(port), timeout=30)
            connection.request("GET", f"/v1/maps/default/subscriptions/{name}/events",
                               headers={"Last-Event-ID": str(last_seen)})
            response = connection.getresponse()
            assert response.status == 200
            events: List[Event] = []
            for raw in response:
                line = raw.decode().rstrip("\n")
                if line.startswith("data: "):
                    d = json.loads(line[len("data: "):])
                    if d["kind"] in ("ENTER", "EXIT"):
                        events.append((d["kind"].lower(), int(d["map_version"]), int(d["subject"]["id"]),
                                       int(d["reference"]["id"])))
                if len(events) == len(missed):
                    break
            connection.close()
            assert events == missed
    finally:
        assert server.stop() == 0, server.log()
