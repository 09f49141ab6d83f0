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
