"""The semmap client: one :class:`Client` per server connection.

A Client wraps one gRPC channel and the three services of ``semmap.v1``
(ingest, queries, maps) with a method per call that takes Python values and
returns the dataclasses of :mod:`semmap.types`. Failed calls raise the
:mod:`semmap.errors` exception for the server's status code, with its message.

Threading: a Client may be used from several threads at once (gRPC channels
are thread-safe). A :class:`Watch` or :class:`IngestStream` is read by one
thread; any thread may close it.
"""

from __future__ import annotations

import collections
import dataclasses
import datetime
import functools
import json
import os
import queue
import threading
import time
import weakref
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Tuple, TypeVar, Union

import grpc

from . import _convert
from .errors import Cancelled, FailedPrecondition, InvalidArgument, SemmapError, Unavailable, from_grpc
from .types import (
    ChangeEvent,
    ChangeLog,
    Filter,
    Frame,
    FrameResult,
    Georeference,
    MapInfo,
    Neighbour,
    Object,
    Pair,
    Region,
    Relation,
    Representation,
    Results,
    Selector,
    StandingQuery,
    Subscription,
    SubscriptionEvent,
    TransitionKind,
)
from .v1 import (
    ingest_pb2,
    ingest_pb2_grpc,
    maps_pb2,
    maps_pb2_grpc,
    query_pb2,
    query_pb2_grpc,
)

__all__ = ["Client", "Watch", "SubscriptionStream", "ResumingStream", "IngestStream", "DEFAULT_ADDRESS"]

DEFAULT_ADDRESS = "127.0.0.1:50051"  # semmapd's default --grpc
DEFAULT_TIMEOUT_S = 30.0  # per unary call, as the C++ client
DEFAULT_MAX_MESSAGE_BYTES = 64 << 20  # as semmapd's server.max_message_bytes
DEFAULT_INGEST_WINDOW = 4  # frames sent ahead of the answers taken, as semmapctl replay
DEFAULT_ROBOT_ID = "python"

Representations = Optional[Iterable[Union[Representation, str]]]
_Reply = TypeVar("_Reply")
_Stream = TypeVar("_Stream", "Watch", "SubscriptionStream", "ResumingStream", "IngestStream")
_Event = TypeVar("_Event")


class _CallDetails(
    collections.namedtuple("_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready",
                                            "compression")),
    grpc.ClientCallDetails,
):
    pass


class _BearerToken(
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
):
    """Adds ``authorization: Bearer TOKEN`` to every call."""

    def __init__(self, token: str) -> None:
        self._metadata = (("authorization", f"Bearer {token}"),)

    def _with_token(self, details: grpc.ClientCallDetails) -> grpc.ClientCallDetails:
        return _CallDetails(details.method, details.timeout, tuple(details.metadata or ()) + self._metadata,
                            details.credentials, details.wait_for_ready, details.compression)

    def intercept_unary_unary(self, continuation, details, request):  # type: ignore[no-untyped-def]
        return continuation(self._with_token(details), request)

    def intercept_unary_stream(self, continuation, details, request):  # type: ignore[no-untyped-def]
        return continuation(self._with_token(details), request)

    def intercept_stream_unary(self, continuation, details, requests):  # type: ignore[no-untyped-def]
        return continuation(self._with_token(details), requests)

    def intercept_stream_stream(self, continuation, details, requests):  # type: ignore[no-untyped-def]
        return continuation(self._with_token(details), requests)


_Method = TypeVar("_Method", bound=Callable[..., Any])


def _argument_errors(method: _Method) -> _Method:
    """A value the request messages refuse (protobuf raises ValueError or
    TypeError, e.g. ``k=-1`` for an unsigned field) is an InvalidArgument
    naming the call, like every other bad argument."""

    @functools.wraps(method)
    def checked(*args: Any, **kwargs: Any) -> Any:
        try:
            return method(*args, **kwargs)
        except SemmapError:
            raise
        except (ValueError, TypeError) as e:
            raise InvalidArgument(f"{method.__name__}: {e}") from None

    return checked  # type: ignore[return-value]


class Client:
    """A connection to semmapd.

    >>> with semmap.Client("127.0.0.1:50051", map="default") as client:
    ...     for mug in client.objects(label="cup", min_likelihood=0.5):
    ...         print(mug.id, mug.centroid_2d)

    ``map`` is the map every call uses unless it is given one (``None``: the
    server's default map). ``timeout_s`` bounds each unary call; streams
    (:meth:`watch`, :meth:`ingest`) have no deadline. The channel connects
    lazily: an unreachable server shows as :class:`semmap.errors.Unavailable`
    on the first call, or use :meth:`wait_for_server`.

    For a server with TLS (``tls.cert_file``) pass ``tls=True`` and, unless
    its certificate comes from a CA the system trusts, ``root_certificates``
    (PEM bytes of the CA). A server that requires client certificates
    (``tls.client_ca_file``) also wants ``certificate_chain`` and
    ``private_key`` (PEM bytes). Any of the three implies ``tls=True``.
    """

    def __init__(
        self,
        address: str = DEFAULT_ADDRESS,
        map: Optional[str] = None,  # noqa: A002 - the name users know from semmapctl --map
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        robot_id: str = DEFAULT_ROBOT_ID,
        token: Optional[str] = None,
        tls: bool = False,
        root_certificates: Optional[bytes] = None,
        certificate_chain: Optional[bytes] = None,
        private_key: Optional[bytes] = None,
    ) -> None:
        self.address = address
        self.map = map
        self.timeout_s = timeout_s
        self.robot_id = robot_id
        if (certificate_chain is None) != (private_key is None):
            raise ValueError("a client certificate needs its private key and a key its certificate: give both or neither")
        options = [
            ("grpc.max_send_message_length", max_message_bytes),
            ("grpc.max_receive_message_length", max_message_bytes),
        ]
        credentials = None
        if tls or root_certificates is not None or certificate_chain is not None:
            credentials = grpc.ssl_channel_credentials(root_certificates, private_key, certificate_chain)
        # A server with access control wants a bearer token on every call.
        token = token if token is not None else os.environ.get("SEMMAP_TOKEN")
        self._channel = self._open_channel(address, credentials, options, token)
        self._ingest = ingest_pb2_grpc.IngestServiceStub(self._channel)
        self._query = query_pb2_grpc.QueryServiceStub(self._channel)
        self._maps = maps_pb2_grpc.MapServiceStub(self._channel)
        self._lock = threading.Lock()  # guards _closed and _streams
        self._closed = False
        self._streams: "weakref.WeakSet[Union[Watch, IngestStream]]" = weakref.WeakSet()

    def _open_channel(self, address: str, credentials: Optional[grpc.ChannelCredentials],
                      options: List[Tuple[str, Any]], token: Optional[str]) -> Any:
        """The channel the stubs use (AsyncClient: an asyncio one)."""
        if credentials is not None:
            channel = grpc.secure_channel(address, credentials, options=options)
        else:
            channel = grpc.insecure_channel(address, options=options)
        return grpc.intercept_channel(channel, _BearerToken(token)) if token else channel

    # --- lifetime ---

    def close(self) -> None:
        """Closes the channel. Open watches end quietly; open ingest streams
        raise :class:`Cancelled` (frames not yet answered may or may not have
        been applied). Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            streams = list(self._streams)
        for stream in streams:
            stream._abort()
        self._channel.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client({self.address!r}, map={self.map!r}{', closed' if self._closed else ''})"

    def wait_for_server(self, timeout_s: float = 10.0) -> None:
        """Blocks until the channel is connected; :class:`Unavailable` after ``timeout_s``."""
        self._check_open()
        try:
            grpc.channel_ready_future(self._channel).result(timeout=timeout_s)
        except grpc.FutureTimeoutError:
            raise Unavailable(f"cannot reach semmapd at {self.address} within {timeout_s:g} s") from None

    # --- queries ---

    @_argument_errors
    def objects(
        self,
        label: Union[None, str, Iterable[str]] = None,
        *,
        ids: Iterable[int] = (),
        min_likelihood: float = 0.0,
        region: Optional[Region] = None,
        region_test: str = "centroid",
        limit: int = 0,
        seen_by: Optional[str] = None,
        representations: Representations = None,
        include_tentative: bool = False,
        map: Optional[str] = None,  # noqa: A002
    ) -> Results[Object]:
        """Objects passing every given criterion, ascending by id.

        ``label``: a query term or several (synonyms apply, any may match);
        ``region``: a :class:`Box`, :class:`Circle` or :class:`Polygon` that
        the footprint's centroid must lie in (``region_test="centroid"``), or
        the footprint must touch (``"intersects"``) or lie in entirely
        (``"within"``: "objects inside the table's footprint");
        ``seen_by``: a robot id;
        ``limit`` 0 = all. ``representations`` picks the object parts sent
        (default: all but the point cloud). ``include_tentative``: also
        objects not yet confirmed (default: confirmed only).
        """
        f = Filter(
            labels=_labels(label),
            ids=list(ids),
            min_likelihood=min_likelihood,
            region=region,
            limit=limit,
            seen_by=seen_by,
            include_tentative=include_tentative,
            region_test=region_test,
        )
        request = query_pb2.ListObjectsRequest(
            map=self._map(map),
            filter=_convert.filter_to_proto(f),
            representations=_convert.representations(representations),
        )
        return self._call(self._query.ListObjects, request,
                          lambda reply: Results((_convert.object_from_proto(o) for o in reply.objects), reply.map_version))

    @_argument_errors
    def get(
        self,
        id: int,  # noqa: A002 - the object's id
        *,
        representations: Representations = None,
        cloud: bool = False,
        map: Optional[str] = None,  # noqa: A002
    ) -> Object:
        """One object by id; ``cloud=True`` adds its point cloud.
        :class:`NotFound` if the map has no such object (any more)."""
        request = query_pb2.GetObjectRequest(
            map=self._map(map), id=_object_id(id), representations=_convert.representations(representations, cloud)
        )
        return self._call(self._query.GetObject, request, _convert.object_from_proto)

    @_argument_errors
    def nearest(
        self,
        label: Selector = None,
        *,
        x: float,
        y: float,
        k: int = 1,
        min_likelihood: float = 0.0,
        region: Optional[Region] = None,
        seen_by: Optional[str] = None,
        representations: Representations = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> Results[Neighbour]:
        """The ``k`` objects nearest to the point (x, y), by footprint distance
        (0 inside), ascending, ties by id. ``label`` may also be ids or a Filter."""
        f = _convert.selector_to_filter(
            label, "nearest", min_likelihood=min_likelihood, region=region, seen_by=seen_by
        )
        request = query_pb2.NearestRequest(
            map=self._map(map),
            k=k,
            filter=_convert.filter_to_proto(f),
            representations=_convert.representations(representations),
        )
        request.point.x, request.point.y = x, y
        return self._call(self._query.Nearest, request, lambda reply: Results(
            (Neighbour(_convert.object_from_proto(n.object), n.distance_m) for n in reply.neighbours),
            reply.map_version,
        ))

    @_argument_errors
    def near(
        self,
        subject: Selector,
        to: Selector,
        within: float,
        *,
        min_likelihood: float = 0.0,
        limit: int = 0,
        representations: Representations = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> Results[Pair]:
        """Pairs "subject near reference within ``within`` metres" (footprint
        distance), ascending by distance, then subject id, then reference id.

        ``client.near("cup", to="coffee machine", within=1.5)``. Each side is a
        label, id, Object, list or :class:`Filter`; ``min_likelihood`` applies
        to sides not given as a Filter; ``limit`` caps the number of pairs.
        """
        subject_filter = _convert.selector_to_filter(subject, "near: subject", min_likelihood=min_likelihood)
        if limit:
            subject_filter = _with_limit(subject_filter, limit)
        request = query_pb2.NearRequest(
            map=self._map(map),
            subject=_convert.filter_to_proto(subject_filter),
            reference=_convert.filter_to_proto(
                _convert.selector_to_filter(to, "near: to", min_likelihood=min_likelihood)
            ),
            within_m=within,
            representations=_convert.representations(representations),
        )
        return self._call(self._query.Near, request, _pairs)

    @_argument_errors
    def on(
        self,
        subject: Selector = None,
        support: Selector = None,
        *,
        min_likelihood: float = 0.0,
        limit: int = 0,
        representations: Representations = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> Results[Pair]:
        """Pairs "subject on support": the subject's footprint mostly inside
        the support's and its bottom near the support's top. ``distance_m`` is
        the vertical gap. Ascending by subject id, then support id.

        ``client.on("Mug", support="Table")``; ``client.on(support=3)`` is
        everything on object 3. ``None`` on either side means any object.
        """
        subject_filter = _convert.selector_to_filter(subject, "on: subject", min_likelihood=min_likelihood)
        if limit:
            subject_filter = _with_limit(subject_filter, limit)
        request = query_pb2.OnRequest(
            map=self._map(map),
            subject=_convert.filter_to_proto(subject_filter),
            support=_convert.filter_to_proto(
                _convert.selector_to_filter(support, "on: support", min_likelihood=min_likelihood)
            ),
            representations=_convert.representations(representations),
        )
        return self._call(self._query.On, request, _pairs)

    # --- changes ---

    @_argument_errors
    def watch(
        self,
        after_version: Optional[int] = None,
        *,
        label: Union[None, str, Iterable[str]] = None,
        ids: Iterable[int] = (),
        min_likelihood: float = 0.0,
        region: Optional[Region] = None,
        seen_by: Optional[str] = None,
        include_tentative: bool = False,
        reconnect: bool = False,
        idle_timeout_s: Optional[float] = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> "Watch":
        """Follows the map's changes: an iterator of :class:`ChangeEvent` in
        map-version order, for objects whose state passes the filter.

        With ``reconnect`` the stream survives a server restart or a dropped
        connection: it resumes after the last map version it delivered, with
        backoff, and only the server's refusals (:class:`NotFound`,
        :class:`OutOfRange`, ...) end it. With ``idle_timeout_s`` it yields
        ``None`` after that many seconds without an event, so that a loop
        over an idle map can do other work (either option alone works).

        Without ``include_tentative`` the events are those of the confirmed
        map, as :meth:`objects` returns it: a tentative object's events are
        left out and the change that confirms an object comes as its
        ``CREATED``. With it, every object's events with their own kinds.

        ``after_version`` ``None``: only changes from now on. A version (e.g.
        ``results.map_version`` of a query, or the last event's
        ``map_version``): every later event is replayed first, so nothing is
        missed between a query and the watch, or across a reconnect
        (:class:`OutOfRange` if the server's history no longer holds them).

        The iterator runs until closed: ``watch.close()`` (from any thread),
        leaving a ``with`` block, or :meth:`Client.close` end it quietly. It
        raises :class:`NotFound` if the map does not exist or is deleted and
        :class:`Unavailable` when the server shuts down. Errors, like events,
        arrive when iterating.
        """
        self._check_open()
        request = self._watch_request(after_version, label, ids, min_likelihood, region, seen_by, include_tentative,
                                      map)
        if not reconnect and idle_timeout_s is None:
            return self._register(Watch(self, lambda: self._query.Watch(request)))
        if reconnect and after_version is None:
            # Resumable from the first moment: events after the map's version
            # now (those between this and the call are replayed, not lost).
            request.after_map_version = self.map_info(map).map_version

        def start(after: Optional[int]) -> Any:
            if after is not None:
                request.after_map_version = after
            return self._query.Watch(request)

        return self._register(ResumingStream(self, start, _convert.event_from_proto, reconnect, idle_timeout_s,
                                             request.after_map_version if request.HasField("after_map_version") else None))

    def _watch_request(self, after_version: Optional[int], label: Union[None, str, Iterable[str]], ids: Iterable[int],
                       min_likelihood: float, region: Optional[Region], seen_by: Optional[str],
                       include_tentative: bool, map: Optional[str]) -> query_pb2.WatchRequest:  # noqa: A002
        f = Filter(labels=_labels(label), ids=list(ids), min_likelihood=min_likelihood, region=region, seen_by=seen_by,
                   include_tentative=include_tentative)
        request = query_pb2.WatchRequest(map=self._map(map), filter=_convert.filter_to_proto(f))
        if after_version is not None:
            request.after_map_version = _version(after_version, "after_version")
        return request

    @_argument_errors
    def changes(
        self,
        *,
        after_version: Optional[int] = None,
        after_time: Union[None, float, datetime.datetime] = None,
        label: Union[None, str, Iterable[str]] = None,
        ids: Iterable[int] = (),
        min_likelihood: float = 0.0,
        region: Optional[Region] = None,
        seen_by: Optional[str] = None,
        limit: int = 0,
        include_tentative: bool = False,
        map: Optional[str] = None,  # noqa: A002
    ) -> ChangeLog:
        """What changed since a map version or a time (exactly one of them):
        the logged events in map-version order, filtered like :meth:`watch`,
        and the map's version when answered. ``limit`` (0 = all) ends the page
        after the map version in which it is reached (a version is never
        split): :attr:`ChangeLog.truncated` then says that more follow, from
        :attr:`ChangeLog.resume_after_version`.

        ``after_time`` is the server's wall clock (Unix seconds or an aware
        ``datetime``), compared with :attr:`ChangeEvent.recorded_unix_s`.
        :class:`OutOfRange` when the change log no longer reaches back so far.
        """
        if (after_version is None) == (after_time is None):
            raise InvalidArgument("changes(): give exactly one of after_version and after_time")
        f = Filter(
            labels=_labels(label),
            ids=list(ids),
            min_likelihood=min_likelihood,
            region=region,
            seen_by=seen_by,
            limit=limit,
            include_tentative=include_tentative,
        )
        request = query_pb2.ListChangesRequest(map=self._map(map), filter=_convert.filter_to_proto(f))
        if after_version is not None:
            request.after_map_version = _version(after_version, "after_version")
        elif isinstance(after_time, datetime.datetime):
            if after_time.tzinfo is None:
                raise InvalidArgument("changes(): after_time must be timezone-aware (or Unix seconds)")
            request.after_unix_s = after_time.timestamp()
        else:
            request.after_unix_s = float(after_time)  # type: ignore[arg-type]
        return self._call(self._query.ListChanges, request, lambda reply: ChangeLog(
            tuple(_convert.event_from_proto(e) for e in reply.events),
            reply.map_version,
            reply.truncated,
            reply.resume_after_map_version,
        ))

    # --- standing queries ---

    @_argument_errors
    def create_subscription(
        self,
        name: str,
        subject: Selector = None,
        *,
        on: Selector = None,
        near: Selector = None,
        within: Optional[float] = None,
        min_likelihood: float = 0.0,
        map: Optional[str] = None,  # noqa: A002
    ) -> Subscription:
        """Creates the standing query ``name`` (1-64 characters of
        ``[A-Za-z0-9_.-]``), stored with the map and evaluated after every
        frame; :meth:`subscribe` streams its events.

        >>> client.create_subscription("mug-on-table", "Mug", on="Table")
        >>> client.create_subscription("near-the-box", None, near="Box", within=0.3)
        >>> client.create_subscription("counter", semmap.Filter(region=counter, region_test="intersects"))

        Sides are given as for :meth:`on` and :meth:`near` (``None``: any
        object); with neither ``on`` nor ``near`` the query is the subject
        alone. Creating a name that exists with the same query returns it (a
        planner may create its subscriptions at every start);
        :class:`AlreadyExists` with another query.
        """
        if on is not None and near is not None:
            raise InvalidArgument("create_subscription: give on= or near=, not both")
        if (near is None) != (within is None):
            raise InvalidArgument("create_subscription: near= needs within= (metres) and within= needs near=")
        subject_filter = _convert.selector_to_filter(subject, "subscription subject", min_likelihood=min_likelihood)
        if on is not None:
            query = StandingQuery(Relation.ON, subject_filter,
                                  _convert.selector_to_filter(on, "subscription on", min_likelihood=min_likelihood))
        elif near is not None:
            reference = _convert.selector_to_filter(near, "subscription near", min_likelihood=min_likelihood)
            query = StandingQuery(Relation.NEAR, subject_filter, reference, _number(within, "within"))
        else:
            query = StandingQuery(Relation.MATCHES, subject_filter)
        request = query_pb2.CreateSubscriptionRequest(map=self._map(map))
        request.subscription.name = name
        request.subscription.query.CopyFrom(_convert.standing_query_to_proto(query))
        return self._call(self._query.CreateSubscription, request, _convert.subscription_from_proto)

    @_argument_errors
    def subscription(self, name: str, *, map: Optional[str] = None) -> Subscription:  # noqa: A002
        """One subscription with its current match count; :class:`NotFound`
        if the map has none of that name."""
        request = query_pb2.GetSubscriptionRequest(map=self._map(map), name=name)
        return self._call(self._query.GetSubscription, request, _convert.subscription_from_proto)

    @_argument_errors
    def subscriptions(self, *, map: Optional[str] = None) -> List[Subscription]:  # noqa: A002
        """The map's subscriptions, ascending by name."""
        return self._call(self._query.ListSubscriptions, query_pb2.ListSubscriptionsRequest(map=self._map(map)),
                          lambda reply: [_convert.subscription_from_proto(s) for s in reply.subscriptions])

    @_argument_errors
    def delete_subscription(self, name: str, *, map: Optional[str] = None) -> None:  # noqa: A002
        """Deletes a subscription and its stored events; its streams end with
        :class:`NotFound`."""
        return self._call(self._query.DeleteSubscription,
                          query_pb2.DeleteSubscriptionRequest(map=self._map(map), name=name), _nothing)

    @_argument_errors
    def subscribe(
        self,
        name: str,
        *,
        after_version: Optional[int] = None,
        inside: bool = False,
        callback: Optional[Callable[[SubscriptionEvent], Any]] = None,
        reconnect: bool = False,
        idle_timeout_s: Optional[float] = None,
        map: Optional[str] = None,  # noqa: A002
    ) -> "SubscriptionStream":
        """The events of subscription ``name``: ENTER when an object (pair)
        starts to satisfy it, EXIT when it stops, in map-version order.

        >>> for event in client.subscribe("mug-on-table", inside=True):
        ...     print(event.kind, event.subject.label, event.map_version)

        The stream first sends, with ``inside``, an INSIDE event for every
        object (pair) satisfying the query now, then one SYNCED event whose
        ``map_version`` is where it stands (and another after every 256 map
        versions without a transition). To resume after a reconnect or a
        restart, pass the newest ``map_version`` seen as ``after_version``: every transition after it is
        replayed first (:class:`OutOfRange` once the history no longer
        reaches back, or for a version before the subscription was created).

        Iterate the returned stream, or give ``callback``: it is then called
        with each event on a thread of the stream's own until the stream is
        closed or fails (:attr:`SubscriptionStream.error`); a callback that
        raises ends the stream with that error. Either way the stream ends
        as :meth:`watch` does (``close()``, its ``with`` block, closing the
        client; :class:`NotFound` when the subscription or the map is
        deleted, :class:`Unavailable` when the server shuts down).
        ``reconnect`` and ``idle_timeout_s`` as for :meth:`watch`: a
        reconnecting stream resumes after the newest ``map_version`` it
        delivered (no INSIDE events again). ``inside`` with ``after_version``
        is :class:`InvalidArgument` (a resumed stream replays transitions).
        """
        self._check_open()
        _check_resume(after_version, inside)
        request = query_pb2.SubscribeRequest(map=self._map(map), name=name, inside=bool(inside))
        if after_version is not None:
            request.after_map_version = _version(after_version, "after_version")
        if reconnect or idle_timeout_s is not None:

            def start(after: Optional[int]) -> Any:
                if after is not None:
                    request.after_map_version = after
                    request.inside = False
                return self._query.Subscribe(request)

            stream: Any = self._register(ResumingStream(self, start, _convert.subscription_event_from_proto,
                                                        reconnect, idle_timeout_s, after_version))
        else:
            stream = self._register(SubscriptionStream(self, lambda: self._query.Subscribe(request)))
        if callback is not None:
            stream._run_in_thread(callback)
        return stream

    # --- ingest ---

    @_argument_errors
    def ingest(
        self,
        frames: Iterable[Frame],
        *,
        robot_id: Optional[str] = None,
        map: Optional[str] = None,  # noqa: A002
        window: int = DEFAULT_INGEST_WINDOW,
    ) -> "IngestStream":
        """Streams frames into the map and returns the server's answers, one
        :class:`FrameResult` per frame, as an iterator.

        >>> for result in client.ingest(detector_frames(), robot_id="arm-cam"):
        ...     if not result.ok:
        ...         print("frame", result.sequence, "refused:", result.message)

        Frames are read from ``frames`` (on a gRPC thread) while you iterate;
        at most ``window`` are sent ahead of the results you have taken.
        A refused frame is a result with ``ok`` False and the server's code
        and message; the stream goes on. Results come in the order the server
        answers them (frames into different maps may overtake each other), so
        match them to frames by ``sequence``. ``robot_id``/``map`` apply to frames
        that do not name their own. If iterating ``frames`` raises, the frames
        sent before are still answered, then that exception is raised.
        """
        if not isinstance(window, int) or window < 1:
            raise InvalidArgument(f"ingest: window must be an integer >= 1, got {window!r}")
        self._check_open()
        stream = IngestStream(
            self,
            iter(frames),
            robot_id=robot_id if robot_id is not None else self.robot_id,
            map_name=self._map(map),
            window=window,
        )
        return self._register(stream)

    # --- maps ---

    def maps(self) -> List[MapInfo]:
        """Every map on the server, ascending by name."""
        return self._call(self._maps.ListMaps, maps_pb2.ListMapsRequest(),
                          lambda reply: [_convert.map_info_from_proto(m) for m in reply.maps])

    @_argument_errors
    def map_info(self, name: Optional[str] = None) -> MapInfo:
        """One map's counters, including per-robot frame statistics
        (default: the client's map). :class:`NotFound` if it does not exist."""
        return self._call(self._maps.GetMap, maps_pb2.GetMapRequest(name=self._map(name)), _convert.map_info_from_proto)

    @_argument_errors
    def create_map(self, name: str, georeference: Optional[Georeference] = None) -> MapInfo:
        """Creates an empty map (1-64 characters of ``[A-Za-z0-9_.-]``);
        :class:`AlreadyExists` if there is one of that name. (Ingesting into a
        map that does not exist creates it too.) With a
        :class:`Georeference`, its exports are WGS84."""
        request = maps_pb2.CreateMapRequest(name=name)
        if georeference is not None:
            request.georeference.CopyFrom(_convert.georeference_to_proto(georeference))
        return self._call(self._maps.CreateMap, request, _convert.map_info_from_proto)

    @_argument_errors
    def set_georeference(self, georeference: Optional[Georeference], name: Optional[str] = None) -> MapInfo:
        """Places the map on the Earth (``None``: makes it a local map again);
        :class:`InvalidArgument` for a position out of range."""
        request = maps_pb2.UpdateMapRequest(name=self._map(name))
        if georeference is None:
            request.clear_georeference = True
        else:
            request.georeference.CopyFrom(_convert.georeference_to_proto(georeference))
        return self._call(self._maps.UpdateMap, request, _convert.map_info_from_proto)

    @_argument_errors
    def delete_map(self, name: str) -> None:
        """Deletes a map and its stored state; its watchers end with NotFound."""
        return self._call(self._maps.DeleteMap, maps_pb2.DeleteMapRequest(name=name), _nothing)

    @_argument_errors
    def export_geojson(self, name: Optional[str] = None, local_frame: bool = False) -> Dict[str, Any]:
        """The map as a GeoJSON FeatureCollection (parsed), one Feature per
        object, readable by ``semmapctl eval`` once written with
        ``json.dump``: WGS84 longitude / latitude for a georeferenced map
        (RFC 7946, ``"frame": "WGS84"``), map-frame metres for a local one or
        with ``local_frame`` (the format of ``semmapctl replay --save``)."""
        request = maps_pb2.ExportMapRequest(name=self._map(name), local_frame=local_frame)
        return self._call(self._maps.ExportMap, request, lambda reply: json.loads(reply.geojson))

    def backup(self, path: Union[str, "os.PathLike[str]"]) -> int:
        """Writes a consistent copy of the server's whole database (every map)
        to ``path``, through a temporary file renamed when complete; returns its
        size. ``semmapd --db PATH`` serves it. :class:`FailedPrecondition` when
        the server keeps its maps in memory only."""
        self._check_open()
        target = os.fspath(path)
        partial = target + ".partial"
        written = 0
        try:
            with open(partial, "wb") as out:
                for chunk in self._maps.BackupDatabase(maps_pb2.BackupDatabaseRequest()):
                    out.write(chunk.data)
                    written += len(chunk.data)
            os.replace(partial, target)
        except grpc.RpcError as e:
            raise from_grpc(e, self.address) from None
        finally:
            if os.path.exists(partial):
                os.remove(partial)
        return written

    # --- internals ---

    def _map(self, name: Optional[str]) -> str:
        chosen = name if name is not None else self.map
        return chosen or ""  # empty = the server's default map

    def _check_open(self) -> None:
        if self._closed:
            raise FailedPrecondition(f"this semmap.Client for {self.address} is closed")

    def _call(self, method: Callable[..., Any], request: Any, convert: Callable[[Any], _Reply]) -> _Reply:
        """Runs a unary call and converts its reply (AsyncClient: a coroutine
        doing the same, so that both share every method's request building)."""
        return convert(self._unary(method, request))

    def _unary(self, method: Callable[..., _Reply], request: Any) -> _Reply:
        self._check_open()
        try:
            return method(request, timeout=self.timeout_s)
        except grpc.RpcError as e:
            self._check_open()  # closed meanwhile: that, not the server, ended the call
            raise from_grpc(e, self.address) from None

    def _register(self, stream: _Stream) -> _Stream:
        with self._lock:
            if self._closed:
                stream.close()
                raise FailedPrecondition(f"this semmap.Client for {self.address} is closed")
            self._streams.add(stream)
        return stream

    def _forget(self, stream: Union["Watch", "SubscriptionStream", "IngestStream"]) -> None:
        with self._lock:
            self._streams.discard(stream)


class _ServerStream(Iterator[_Event]):
    """A server stream of events until closed: iterate it on one thread;
    ``close()`` may be called from any thread and makes the iteration end
    (StopIteration), as do leaving its ``with`` block and closing the client.
    """

    def __init__(self, client: Client, start: Callable[[], Any], convert: Callable[[Any], _Event]) -> None:
        self._client = client
        self._convert = convert
        self._closed = False
        self._call = start()  # the call starts now, not at the first next()

    def __iter__(self) -> "_ServerStream[_Event]":
        return self

    def __next__(self) -> _Event:
        if self._closed:
            raise StopIteration
        try:
            message = next(self._call)
        except grpc.RpcError as e:
            self._client._forget(self)  # type: ignore[arg-type]
            if self._closed or (self._client.closed and e.code() == grpc.StatusCode.CANCELLED):
                raise StopIteration from None
            raise from_grpc(e, self._client.address) from None
        return self._convert(message)

    def close(self) -> None:
        """Cancels the stream; the iterating thread (if any) stops. Idempotent."""
        self._closed = True
        self._call.cancel()
        self._client._forget(self)  # type: ignore[arg-type]

    _abort = close  # the client is closing

    def __enter__(self) -> "_ServerStream[_Event]":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True) and hasattr(self, "_call"):
            self._call.cancel()


class Watch(_ServerStream[ChangeEvent]):
    """The change events of :meth:`Client.watch`, until closed."""

    def __init__(self, client: Client, start: Callable[[], Any]) -> None:
        super().__init__(client, start, _convert.event_from_proto)


class _CallbackThread:
    """For a stream given a callback: a thread of its own iterates it and
    calls the callback with each event (idle ``None`` ticks are not passed)."""

    error: Optional[BaseException] = None  # what ended a callback stream, if not close()
    _thread: Optional[threading.Thread] = None

    def _run_in_thread(self, callback: Callable[[Any], Any]) -> None:
        def run() -> None:
            try:
                for event in self:  # type: ignore[attr-defined]
                    if event is not None:
                        callback(event)
            except BaseException as e:  # noqa: BLE001 - kept for the caller, who asks for it
                self.error = e
                self.close()  # type: ignore[attr-defined]

        self._thread = threading.Thread(target=run, name="semmap-subscription", daemon=True)
        self._thread.start()

    def wait(self, timeout_s: Optional[float] = None) -> bool:
        """With a callback: waits until the stream has ended (True) or
        ``timeout_s`` passed (False). Without one it has no thread: True."""
        if self._thread is None:
            return True
        self._thread.join(timeout_s)
        return not self._thread.is_alive()


class SubscriptionStream(_ServerStream[SubscriptionEvent], _CallbackThread):
    """The events of :meth:`Client.subscribe`, until closed: an iterator, or
    with a callback, a thread of its own that calls it."""

    def __init__(self, client: Client, start: Callable[[], Any]) -> None:
        super().__init__(client, start, _convert.subscription_event_from_proto)


class _Resumption:
    """What a stream that reconnects has delivered, so that it resumes after
    the newest map version that has come completely and skips the events of
    a version cut by the reconnect that came already (the server sends a
    version's events in the same order)."""

    def __init__(self, after_version: Optional[int]) -> None:
        self._complete = after_version  # every event up to this version delivered
        self._partial: Optional[int] = None  # the newest version delivered, perhaps not all of it
        self._partial_count = 0  # its events delivered
        self._skip = 0  # of version _partial, still to skip on this connection

    def reconnected(self) -> None:
        """A new call from after_version: the partial version comes again."""
        self._skip = self._partial_count

    def accept(self, event: Any) -> bool:
        """Whether to deliver the event (it is counted if so)."""
        version = event.map_version
        if getattr(event, "kind", None) == TransitionKind.SYNCED:
            if self._partial is not None and version < self._partial:
                return False  # a resumed stream's start: behind what has come already
            self._complete, self._partial, self._partial_count = version, None, 0
            return True
        if version == self._partial and self._skip > 0:
            self._skip -= 1
            return False
        self._skip = 0
        if version == self._partial:
            self._partial_count += 1
        else:
            if self._partial is not None:
                self._complete = self._partial  # a newer version came: the older one is complete
            self._partial, self._partial_count = version, 1
        return True

    @property
    def after_version(self) -> Optional[int]:
        if self._partial is not None:
            return self._partial - 1
        return self._complete


def _check_resume(after_version: Optional[int], inside: bool) -> None:
    # As the server answers it, whether or not the stream reconnects (a
    # reconnecting stream left inside out of its first call before).
    if inside and after_version is not None:
        raise InvalidArgument(
            "subscribe(): inside is for a new stream; a resumed one (after_version) replays the transitions instead")


def _check_idle_timeout(idle_timeout_s: Optional[float]) -> None:
    if idle_timeout_s is not None and not (isinstance(idle_timeout_s, (int, float)) and idle_timeout_s > 0):
        raise InvalidArgument(f"idle_timeout_s must be a number of seconds > 0, got {idle_timeout_s!r}")


class ResumingStream(Iterator[Optional[_Event]], _CallbackThread):
    """A Watch or subscription stream read on a thread of its own, that
    reconnects after a server restart or a dropped connection (UNAVAILABLE,
    or CANCELLED that this client did not ask for) and resumes where it
    stopped, waiting RECONNECT_FIRST_S, then twice as long each time up to
    RECONNECT_MAX_S. A map version's events may come in several messages: a
    version whose events may not all have come is asked for again and the
    ones delivered already are skipped (the server sends them in the same
    order), so every event is delivered once. Yields ``None`` after
    ``idle_timeout_s`` without an event. ``close()`` from any thread."""

    RECONNECT_FIRST_S = 0.1
    RECONNECT_MAX_S = 5.0
    _END = object()

    def __init__(self, client: Client, start: Callable[[Optional[int]], Any], convert: Callable[[Any], _Event],
                 reconnect: bool, idle_timeout_s: Optional[float], after_version: Optional[int]) -> None:
        _check_idle_timeout(idle_timeout_s)
        self._client = client
        self._start = start
        self._convert = convert
        self._reconnect = reconnect
        self._idle_timeout_s = idle_timeout_s
        self._resumption = _Resumption(after_version)
        self._queue: "queue.Queue[Any]" = queue.Queue()
        self._lock = threading.Lock()
        self._closed = False
        self._call: Any = None
        self.reconnects = 0  # how often it has reconnected
        self._thread = threading.Thread(target=self._run, name="semmap-resuming-stream", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        delay = self.RECONNECT_FIRST_S
        while True:
            with self._lock:
                if self._closed:
                    return
                self._call = self._start(self.after_version)
            self._resumption.reconnected()
            try:
                for message in self._call:
                    event = self._convert(message)
                    delay = self.RECONNECT_FIRST_S
                    if self._resumption.accept(event):
                        self._queue.put(event)
                self._queue.put(self._END)  # the server ended it without an error
                return
            except grpc.RpcError as e:
                if self._closed:
                    return
                retry = self._reconnect and e.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)
                if not retry:
                    self._queue.put(from_grpc(e, self._client.address))
                    return
            except BaseException as e:  # noqa: BLE001 - handed to the iterating thread
                self._queue.put(e)
                return
            self.reconnects += 1
            time.sleep(delay)
            delay = min(2 * delay, self.RECONNECT_MAX_S)

    def __iter__(self) -> "ResumingStream[_Event]":
        return self

    def __next__(self) -> Optional[_Event]:
        if self._closed:
            raise StopIteration
        try:
            item = self._queue.get(timeout=self._idle_timeout_s)
        except queue.Empty:
            return None  # idle: nothing for idle_timeout_s
        if item is self._END:
            self._closed = True
            raise StopIteration
        if isinstance(item, BaseException):
            self._closed = True
            self._client._forget(self)  # type: ignore[arg-type]
            raise item
        return item  # type: ignore[no-any-return]

    @property
    def after_version(self) -> Optional[int]:
        """Where a reconnect resumes: after the newest version that has come
        completely (before the one that may not have)."""
        return self._resumption.after_version

    def close(self) -> None:
        """Ends the stream (and its reconnecting); idempotent."""
        with self._lock:
            self._closed = True
            if self._call is not None:
                self._call.cancel()
        self._queue.put(self._END)
        self._client._forget(self)  # type: ignore[arg-type]

    _abort = close  # the client is closing

    def __enter__(self) -> "ResumingStream[_Event]":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()


class IngestStream(Iterator[FrameResult]):
    """The answers of one :meth:`Client.ingest` call, as they arrive.

    ``close()`` (any thread) cancels the stream: frames not yet answered may
    or may not have been applied. ``sent`` and ``answered`` count frames.
    """

    def __init__(
        self, client: Client, frames: Iterator[Frame], *, robot_id: str, map_name: str, window: int
    ) -> None:
        self._client = client
        self._frames = frames
        self._robot_id = robot_id
        self._map_name = map_name
        self._window = window
        self._cond = threading.Condition()  # guards the counters and flags below
        self.sent = 0
        self.answered = 0
        self._closed = False  # by close()
        self._aborted = False  # by Client.close()
        self._done = False  # the call ended
        self._frames_error: Optional[BaseException] = None  # raised by `frames`, re-raised at the end
        self._call = client._ingest.Ingest(self._requests())

    def _requests(self) -> Iterator[ingest_pb2.IngestRequest]:
        """Runs on gRPC's request thread: one frame whenever the window has room."""
        position = 0
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stopping() or self.sent - self.answered < self._window)
                if self._stopping():
                    return
            try:
                frame = next(self._frames)
                message = _convert.frame_to_proto(frame, position, self._robot_id, self._map_name)
            except StopIteration:
                return
            except BaseException as e:  # noqa: BLE001 - handed to the reading thread
                with self._cond:
                    self._frames_error = e
                return
            position += 1
            with self._cond:
                self.sent += 1
            yield ingest_pb2.IngestRequest(frame=message)

    def __iter__(self) -> "IngestStream":
        return self

    def __next__(self) -> FrameResult:
        if self._closed or self._done:
            raise StopIteration
        try:
            reply = next(self._call)
        except StopIteration:
            self._finished()
            with self._cond:
                error, self._frames_error = self._frames_error, None
            if error is not None:
                raise error
            raise
        except grpc.RpcError as e:
            self._finished()
            if self._closed:
                raise StopIteration from None
            if self._aborted:
                raise Cancelled(
                    f"ingest into semmapd at {self._client.address} cancelled: the client was closed with "
                    f"{self.sent - self.answered} of {self.sent} frames unanswered"
                ) from None
            raise from_grpc(e, self._client.address) from None
        with self._cond:
            self.answered += 1
            self._cond.notify_all()
        return _convert.frame_result_from_proto(reply)

    def results(self) -> List[FrameResult]:
        """Waits for every frame's answer; the results in arrival order."""
        return list(self)

    def close(self) -> None:
        """Cancels the stream. Idempotent."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._call.cancel()
        self._client._forget(self)

    def _abort(self) -> None:
        with self._cond:
            self._aborted = True
            self._cond.notify_all()
        self._call.cancel()

    def _stopping(self) -> bool:
        return self._closed or self._aborted or self._done

    def _finished(self) -> None:
        with self._cond:
            self._done = True
            self._cond.notify_all()
        self._client._forget(self)

    def __enter__(self) -> "IngestStream":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True) and not self._done:
            self.close()


def _labels(label: Union[None, str, Iterable[str]]) -> List[str]:
    if label is None:
        return []
    if isinstance(label, str):
        return [label]
    return list(label)


def _with_limit(f: Filter, limit: int) -> Filter:
    return dataclasses.replace(f, limit=limit)


def _object_id(value: Any) -> int:
    if isinstance(value, Object):
        return value.id
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidArgument(f"an object id is an integer >= 0, got {value!r}")
    return value


def _pairs(reply: query_pb2.PairsResponse) -> Results[Pair]:
    return Results((_convert.pair_from_proto(p) for p in reply.pairs), reply.map_version)


def _nothing(reply: Any) -> None:
    return None


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidArgument(f"{what} must be a number, got {value!r}")
    return float(value)


def _version(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidArgument(f"{what} is a map version, an integer >= 0; got {value!r}")
    return value

