"""The asyncio client: the same answers and errors as the blocking one,
streams as async iterators (ingest, watch, subscribe), and a connection that
works again after semmapd restarts on the same address."""

from __future__ import annotations

import asyncio

import pytest

import semmap
from support import start_semmapd


def test_async_queries_answer_as_the_blocking_client_does(server, sample_client, sample_map):
    async def main():
        async with semmap.AsyncClient(server.address, map=sample_map.map) as client:
            await client.wait_for_server()
            objects = await client.objects()
            near = await client.near("cup", to="box", within=0.5)
            info = await client.map_info()
            with pytest.raises(semmap.NotFound):
                await client.objects(map="no-such-map")
            with pytest.raises(semmap.InvalidArgument, match="nearest"):
                await client.nearest("chair", x=0, y=0, k=-1)
            return objects, near, info

    objects, near, info = asyncio.run(main())
    assert objects == sample_client.objects() and objects.map_version == sample_client.objects().map_version
    assert near == sample_client.near("cup", to="box", within=0.5)
    assert info.object_count == sample_client.map_info().object_count


def test_async_streams_ingest_watch_and_subscribe(server, sample):
    frames = list(sample)[:20]
    map_name = "async-streams"

    async def main():
        async with semmap.AsyncClient(server.address, map=map_name) as client:
            await client.create_map(map_name)
            await client.create_subscription("near-the-box", None, near="Box", within=0.3)
            events = []

            async def follow_changes(count):
                async for event in client.watch(after_version=0, include_tentative=True):
                    events.append(event)
                    if len(events) == count:
                        return

            results = [r async for r in client.ingest(frames, robot_id="async")]
            assert all(r.ok for r in results) and len(results) == len(frames)
            logged = (await client.changes(after_version=0, include_tentative=True)).events
            near = await client.near(None, to="Box", within=0.3)
            expected_count = len(near)
            await asyncio.wait_for(follow_changes(len(logged)), 30)
            stored = []
            async for event in client.subscribe("near-the-box", after_version=0):
                stored.append(event)
                if len([e for e in stored if e.kind == semmap.TransitionKind.ENTER]) >= expected_count:
                    break
            return events, logged, stored, near

    events, logged, stored, near = asyncio.run(main())
    assert [(e.map_version, e.object_id, e.kind) for e in events] == [(e.map_version, e.object_id, e.kind) for e in logged]
    entered = {(e.subject.id, e.reference.id) for e in stored if e.kind == semmap.TransitionKind.ENTER}
    assert entered == {(p.subject.id, p.reference.id) for p in near}


def test_an_async_client_works_again_after_semmapd_restarts(semmapd_binary, tmp_path, sample):
    frames = list(sample)[:6]
    servers = [start_semmapd(semmapd_binary, tmp_path)]
    address = servers[0].address

    async def main():
        async with semmap.AsyncClient(address) as client:
            first = [r async for r in client.ingest(frames[:3], robot_id="async")]
            assert servers[0].stop() == 0  # the channel loses its server
            servers.append(start_semmapd(semmapd_binary, tmp_path, grpc_address=address))
            await client.wait_for_server(30)
            second = [r async for r in client.ingest(frames[3:], robot_id="async")]
            return first + second, await client.map_info()

    try:
        results, info = asyncio.run(main())
    finally:
        for server in servers:
            server.stop()
    assert all(r.ok for r in results) and len(results) == 6
    assert info.frames_applied == 6, "the map was reloaded and went on"


def test_async_reconnecting_streams_follow_the_map_across_a_restart(semmapd_binary, tmp_path, sample):
    """The async watch and subscribe with reconnect=True: every logged event
    once, in order, across a restart of semmapd on the same address; idle
    ticks (None) while nothing happens."""
    frames = list(sample)
    half = len(frames) // 2
    servers = [start_semmapd(semmapd_binary, tmp_path)]
    address = servers[0].address

    async def main():
        async with semmap.AsyncClient(address) as client:
            await client.create_subscription("near-the-box", None, near="Box", within=0.3)
            events, transitions, ticks = [], [], [0]

            async def follow(stream, into):
                async for event in stream:
                    if event is None:
                        ticks[0] += 1
                    else:
                        into.append(event)

            watch = asyncio.ensure_future(follow(client.watch(include_tentative=True, reconnect=True,
                                                              idle_timeout_s=0.2), events))
            subscription = asyncio.ensure_future(follow(client.subscribe("near-the-box", reconnect=True,
                                                                         idle_timeout_s=0.2), transitions))
            while ticks[0] < 2:
                await asyncio.sleep(0.05)
            assert all([r.ok async for r in client.ingest(frames[:half], robot_id="replay")])
            before = (await client.map_info()).map_version
            while not (events and events[-1].map_version == before):
                await asyncio.sleep(0.05)
            assert servers[0].stop() == 0
            servers.append(start_semmapd(semmapd_binary, tmp_path, grpc_address=address))
            await client.wait_for_server(30)
            assert all([r.ok async for r in client.ingest(frames[half:], robot_id="replay")])
            final = (await client.map_info()).map_version
            logged = (await client.changes(after_version=0, include_tentative=True)).events
            stored = []
            async for e in client.subscribe("near-the-box", after_version=0, idle_timeout_s=1.0):
                if e is None:
                    break
                stored.append(e)
            await asyncio.wait_for(_until(lambda: events and events[-1].map_version == final), 60)
            moved = [e for e in stored if e.kind != semmap.TransitionKind.SYNCED]
            await asyncio.wait_for(
                _until(lambda: len([e for e in transitions if e.kind != semmap.TransitionKind.SYNCED]) == len(moved)),
                60)
            watch.cancel()
            subscription.cancel()
            return events, logged, transitions, moved

    try:
        events, logged, transitions, moved = asyncio.run(main())
    finally:
        for server in servers:
            server.stop()
    key = lambda e: (e.map_version, e.object_id, e.kind)  # noqa: E731
    assert [key(e) for e in events] == [key(e) for e in logged], "every logged event, once, in order"
    assert moved, "the sample gives near-the-box transitions"
    assert [(e.kind, e.map_version, e.subject.id) for e in transitions if e.kind != semmap.TransitionKind.SYNCED] \
        == [(e.kind, e.map_version, e.subject.id) for e in moved]


async def _until(condition):
    while not condition():
        await asyncio.sleep(0.05)


def test_async_idle_timeout_is_checked(server):
    async def main():
        async with semmap.AsyncClient(server.address) as client:
            with pytest.raises(semmap.InvalidArgument, match="idle_timeout_s must be a number of seconds > 0"):
                client.watch(idle_timeout_s=0)
            for reconnect in (False, True):
                with pytest.raises(semmap.InvalidArgument, match="inside is for a new stream"):
                    client.subscribe("mugs", after_version=0, inside=True, reconnect=reconnect)

    asyncio.run(main())
