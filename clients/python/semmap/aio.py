"""semmap for asyncio programs: :class:`AsyncClient` has the methods of
:class:`semmap.Client` as coroutines over ``grpc.aio``, and its streams
(:meth:`AsyncClient.watch`, :meth:`~AsyncClient.subscribe`,
:meth:`~AsyncClient.ingest`) are async iterators.

>>> async with semmap.AsyncClient("127.0.0.1:50051") as client:
...     for pair in await client.near("cup", to="box", within=0.5):
...         print(pair.subject.id)
...     async for event in client.subscribe("mug-on-table", inside=True):
...         print(event.kind, event.subject.label)

The unary methods share the Client's request building (its ``_call`` runs
them on the blocking channel, this one's awaits them on an asyncio channel),
so the two clients take the same arguments and raise the same errors. Use an
AsyncClient from one event loop.
"""

from __future__ import annotations

import asyncio
import os
from typing import Any, AsyncIterator, Callable, Iterable, List, Optional, Tuple, TypeVar, Union

import grpc
import grpc.aio

from . import _convert
from .client import (
    Client,
    ResumingStream,
    _argument_errors,
    _check_idle_timeout,
    _check_resume,
    _Resumption,
    _version,
)
from .errors import Unavailable, from_grpc
from .types import ChangeEvent, Frame, FrameResult, Region, SubscriptionEvent
from .v1 import ingest_pb2, maps_pb2, query_pb2

__all__ = ["AsyncClient"]

_Reply = TypeVar("_Reply")


class AsyncClient(Client):
    """A connection to semmapd for asyncio programs: the arguments of
    :class:`semmap.Client` (whose constructor opens the channel through
    ``_open_channel``); every unary method returns a coroutine (``await
    client.objects(label="cup")``). Close it with ``await client.close()`` or
    ``async with``."""

    def _open_channel(self, address: str, credentials: Optional[grpc.ChannelCredentials],
                      options: List[Tuple[str, Any]], token: Optional[str]) -> Any:
        # The token goes with each call: grpc.aio channels take no interceptor
        # of the blocking kind.
        self._metadata: Tuple[Tuple[str, str], ...] = (("authorization", f"Bearer {token}"),) if token else ()
        if credentials is not None:
            return grpc.aio.secure_channel(address, credentials, options=options)
        return grpc.aio.insecure_channel(address, options=options)

    async def close(self) -> None:  # type: ignore[override]
        """Closes the channel; open streams end. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        await self._channel.close()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc_info: Any) -> None:
        await self.close()

    async def wait_for_server(self, timeout_s: float = 10.0) -> None:  # type: ignore[override]
        """Waits until the channel is connected (Unavailable after timeout_s)."""
        import asyncio

        self._check_open()
        try:
            await asyncio.wait_for(self._channel.channel_ready(), timeout_s)
        except asyncio.TimeoutError:
            raise Unavailable(f"cannot reach semmapd at {self.address} within {timeout_s:g} s") from None

    def _call(self, method: Callable[..., Any], request: Any, convert: Callable[[Any], _Reply]) -> Any:
        self._check_open()

        async def run() -> _Reply:
            try:
                reply = await method(request, timeout=self.timeout_s, metadata=self._metadata)
            except grpc.aio.AioRpcError as e:
                raise from_grpc(e, self.address) from None
            return convert(reply)

        return run()

    async def _stream(self, call: Any, convert: Callable[[Any], _Reply]) -> AsyncIterator[_Reply]:
        try:
            async for message in call:
                yield convert(message)
        except grpc.aio.AioRpcError as e:
            if e.code() == grpc.StatusCode.CANCELLED and self._closed:
                return
            raise from_grpc(e, self.address) from None
        finally:
            call.cancel()

    async def _resuming(self, start: Callable[[Optional[int]], Any], convert: Callable[[Any], _Reply],
                        reconnect: bool, idle_timeout_s: Optional[float],
                        after_version: Callable[[], Any]) -> AsyncIterator[Optional[_Reply]]:
        """A stream that reconnects as :class:`semmap.ResumingStream` does
        (same backoff, same resumption) and yields None after idle_timeout_s
        without an event; the read it waits on survives the tick."""
        resumption = _Resumption(await after_version())
        delay = ResumingStream.RECONNECT_FIRST_S
        while True:
            call = start(resumption.after_version)
            resumption.reconnected()
            read: Optional[asyncio.Future[Any]] = None
            try:
                while True:
                    if read is None:
                        read = asyncio.ensure_future(call.read())
                    done, _ = await asyncio.wait({read}, timeout=idle_timeout_s)
                    if not done:
                        yield None
                        continue
                    message, read = read.result(), None
                    if message is grpc.aio.EOF:
                        return  # the server ended it without an error
                    event = convert(message)
                    delay = ResumingStream.RECONNECT_FIRST_S
                    if resumption.accept(event):
                        yield event
            except grpc.aio.AioRpcError as e:
                if self._closed and e.code() == grpc.StatusCode.CANCELLED:
                    return
                if not (reconnect and e.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)):
                    raise from_grpc(e, self.address) from None
            finally:
                if read is not None and not read.done():
                    read.cancel()
                call.cancel()
            await asyncio.sleep(delay)
            delay = min(2 * delay, ResumingStream.RECONNECT_MAX_S)

    @_argument_errors
    def watch(  # type: ignore[override]
        self,
        after_version: Optional[int] = None,
        *,
        label: Union[None, str, Iterable[str]] = None,
        ids: Iterable[int] = (),
        min_likelihood: float = 0.0,
        region: Optional[Region] = None,
        seen_by: Optional[str] = None,
        include_tentative: bool = False,
        map: Optional[str] = None,  # noqa: A002
        reconnect: bool = False,
        idle_timeout_s: Optional[float] = None,
    ) -> AsyncIterator[Optional[ChangeEvent]]:
        """:meth:`semmap.Client.watch` as an async iterator (``async for``);
        leaving the loop ends the call. ``reconnect`` and ``idle_timeout_s``
        as there: it follows the map across a server restart or a dropped
        connection, resuming after the last version it delivered, and yields
        None after idle_timeout_s without an event."""
        self._check_open()
        _check_idle_timeout(idle_timeout_s)
        request = self._watch_request(after_version, label, ids, min_likelihood, region, seen_by, include_tentative,
                                      map)
        if not reconnect and idle_timeout_s is None:
            return self._stream(self._query.Watch(request, metadata=self._metadata), _convert.event_from_proto)

        async def first_version() -> Optional[int]:
            if reconnect and after_version is None:
                # Resumable from the first moment (as the blocking watch).
                request.after_map_version = (await self.map_info(map)).map_version
            return request.after_map_version if request.HasField("after_map_version") else None

        def start(after: Optional[int]) -> Any:
            if after is not None:
                request.after_map_version = after
            return self._query.Watch(request, metadata=self._metadata)

        return self._resuming(start, _convert.event_from_proto, reconnect, idle_timeout_s, first_version)

    @_argument_errors
    def subscribe(  # type: ignore[override]
        self,
        name: str,
        *,
        after_version: Optional[int] = None,
        inside: bool = False,
        map: Optional[str] = None,  # noqa: A002
        reconnect: bool = False,
        idle_timeout_s: Optional[float] = None,
    ) -> AsyncIterator[Optional[SubscriptionEvent]]:
        """:meth:`semmap.Client.subscribe` as an async iterator; ``reconnect``
        and ``idle_timeout_s`` as for :meth:`watch`."""
        self._check_open()
        _check_idle_timeout(idle_timeout_s)
        _check_resume(after_version, inside)
        request = query_pb2.SubscribeRequest(map=self._map(map), name=name, inside=bool(inside))
        if after_version is not None:
            request.after_map_version = _version(after_version, "after_version")
        if not reconnect and idle_timeout_s is None:
            return self._stream(self._query.Subscribe(request, metadata=self._metadata),
                                _convert.subscription_event_from_proto)

        async def first_version() -> Optional[int]:
            return after_version

        def start(after: Optional[int]) -> Any:
            if after is not None:
                request.after_map_version = after
                request.inside = False
            return self._query.Subscribe(request, metadata=self._metadata)

        return self._resuming(start, _convert.subscription_event_from_proto, reconnect, idle_timeout_s, first_version)

    def ingest(  # type: ignore[override]
        self,
        frames: Union[Iterable[Frame], AsyncIterator[Frame]],
        *,
        robot_id: Optional[str] = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> AsyncIterator[FrameResult]:
        """Streams frames (an iterable or an async iterable) and yields one
        :class:`FrameResult` per frame as the server answers it (gRPC's flow
        control bounds what is in flight)."""
        self._check_open()
        robot = robot_id if robot_id is not None else self.robot_id
        map_name = self._map(map)

        async def requests() -> AsyncIterator[ingest_pb2.IngestRequest]:
            position = 0
            if hasattr(frames, "__aiter__"):
                async for frame in frames:  # type: ignore[union-attr]
                    yield ingest_pb2.IngestRequest(frame=_convert.frame_to_proto(frame, position, robot, map_name))
                    position += 1
            else:
                for frame in frames:  # type: ignore[union-attr]
                    yield ingest_pb2.IngestRequest(frame=_convert.frame_to_proto(frame, position, robot, map_name))
                    position += 1

        call = self._ingest.Ingest(requests(), metadata=self._metadata)
        return self._stream(call, _convert.frame_result_from_proto)

    async def backup(self, path: Union[str, "os.PathLike[str]"]) -> int:  # type: ignore[override]
        """:meth:`semmap.Client.backup`: a consistent copy of the server's
        database at ``path`` (through a temporary file); its size."""
        self._check_open()
        target = os.fspath(path)
        partial = target + ".partial"
        written = 0
        try:
            with open(partial, "wb") as out:
                async for chunk in self._maps.BackupDatabase(maps_pb2.BackupDatabaseRequest(), metadata=self._metadata):
                    out.write(chunk.data)
                    written += len(chunk.data)
            os.replace(partial, target)
        except grpc.aio.AioRpcError as e:
            raise from_grpc(e, self.address) from None
        finally:
            if os.path.exists(partial):
                os.remove(partial)
        return written
