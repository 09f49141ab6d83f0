"""Errors are exceptions carrying the server's status code and message."""

from __future__ import annotations

import socket

import grpc
import pytest

import semmap
from support import start_semmapd


def test_an_unknown_map_is_not_found(client):
    with pytest.raises(semmap.NotFound) as e:
        client.objects(map="no-such-map")
    assert e.value.code == grpc.StatusCode.NOT_FOUND
    assert "no-such-map" in e.value.message
    assert isinstance(e.value, LookupError) and isinstance(e.value, semmap.SemmapError)
    assert str(e.value) == f"NOT_FOUND: {e.value.message}"
    for call in (lambda: client.map_info("no-such-map"), lambda: client.delete_map("no-such-map"),
                 lambda: client.export_geojson("no-such-map"),
                 lambda: client.changes(after_version=0, map="no-such-map")):
        with pytest.raises(semmap.NotFound, match="no-such-map"):
            call()
    with pytest.raises(semmap.NotFound, match="no-such-map"):
        next(client.watch(map="no-such-map"))


def test_an_unknown_object_is_not_found(sample_client):
    missing = max(o.id for o in sample_client.objects()) + 1000
    with pytest.raises(semmap.NotFound) as e:
        sample_client.get(missing)
    assert f"object {missing}" in e.value.message and "sample" in e.value.message


def test_a_bad_filter_is_an_invalid_argument_with_the_servers_reason(sample_client):
    with pytest.raises(semmap.InvalidArgument) as e:
        sample_client.objects(min_likelihood=2)
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "min_likelihood must be in [0, 1]" in e.value.message
    assert isinstance(e.value, ValueError)
    with pytest.raises(semmap.InvalidArgument, match="polygon needs at least 3 vertices"):
        sample_client.objects(region=semmap.Polygon([(0, 0), (1, 1)]))
    with pytest.raises(semmap.InvalidArgument, match="k must be >= 1"):
        sample_client.nearest("chair", x=0, y=0, k=0)
    with pytest.raises(semmap.InvalidArgument, match="radius must be >= 0"):
        sample_client.near("cup", to="box", within=-1)
    with pytest.raises(semmap.InvalidArgument, match="min_likelihood"):
        sample_client.near("cup", to="box", within=1, min_likelihood=-0.5)
    with pytest.raises(semmap.InvalidArgument, match="min_likelihood"):
        next(sample_client.watch(min_likelihood=1.5))


def test_bad_arguments_are_refused_before_anything_is_sent(sample_client):
    with pytest.raises(semmap.InvalidArgument, match="an object id"):
        sample_client.get("sixteen")
    with pytest.raises(semmap.InvalidArgument, match="representations"):
        sample_client.get(1, representations=["hologram"])
    with pytest.raises(semmap.InvalidArgument, match="near: to"):
        sample_client.near("cup", to=1.5, within=1)
    with pytest.raises(semmap.InvalidArgument, match="region"):
        sample_client.objects(region=((0, 0), (1, 1)))
    with pytest.raises(semmap.InvalidArgument, match="window"):
        sample_client.ingest([], window=0)


def test_values_the_request_messages_refuse_are_invalid_arguments_too(sample_client):
    # protobuf itself refuses these (a negative unsigned, a string for a
    # number): the client's own exception, naming the call, all the same.
    with pytest.raises(semmap.InvalidArgument, match="nearest"):
        sample_client.nearest("chair", x=0, y=0, k=-1)
    with pytest.raises(semmap.InvalidArgument, match="nearest"):
        sample_client.nearest("chair", x="left", y=0)
    with pytest.raises(semmap.InvalidArgument, match="near"):
        sample_client.near("cup", to="box", within="far")
    with pytest.raises(semmap.InvalidArgument, match="objects"):
        sample_client.objects(min_likelihood="high")
    with pytest.raises(semmap.InvalidArgument, match="limit"):
        sample_client.changes(after_version=0, limit=-1)


def test_result_values_are_hashable(sample_client):
    objects = sample_client.objects()
    assert len({o for o in objects}) == len(objects)
    some = objects[0]
    assert hash(some) == hash(sample_client.get(some.id)) and some == sample_client.get(some.id)
    assert some.label_scores == dict(some.label_scores) and some.label in some.label_scores
    pairs = sample_client.near("cup", to="box", within=0.5)
    assert len(set(pairs)) == len(pairs)
    assert hash(semmap.Filter(labels=["cup"])) == hash(semmap.Filter(labels=("cup",)))
    assert hash(sample_client.map_info()) is not None
    query = semmap.StandingQuery(semmap.Relation.ON, semmap.Filter(labels=["Mug"]), semmap.Filter(labels=["Table"]))
    assert hash(query) == hash(semmap.StandingQuery(semmap.Relation.ON, semmap.Filter(labels=("Mug",)),
                                                    semmap.Filter(labels=("Table",))))


def test_map_names_and_duplicates(client):
    with pytest.raises(semmap.InvalidArgument):
        client.create_map("no spaces allowed")
    client.create_map("twice")
    with pytest.raises(semmap.AlreadyExists, match="twice"):
        client.create_map("twice")
    client.delete_map("twice")


def test_a_dead_address_is_unavailable_and_names_it():
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
    with semmap.Client(address, timeout_s=10) as client:
        with pytest.raises(semmap.Unavailable) as e:
            client.maps()
        assert e.value.code == grpc.StatusCode.UNAVAILABLE and address in e.value.message
        with pytest.raises(semmap.Unavailable, match=address):
            client.wait_for_server(timeout_s=0.5)
        with pytest.raises(semmap.Unavailable, match=address):
            next(client.watch())
        with pytest.raises(semmap.Unavailable, match=address):
            client.ingest([]).results()


def test_a_closed_client_refuses_calls(server):
    client = semmap.Client(server.address)
    with client:
        assert isinstance(client.maps(), list)
    assert client.closed
    with pytest.raises(semmap.FailedPrecondition, match="closed"):
        client.maps()
    client.close()  # idempotent


def test_error_for_picks_the_class_of_the_code():
    assert isinstance(semmap.errors.error_for(grpc.StatusCode.RESOURCE_EXHAUSTED, "disk full"),
                      semmap.ResourceExhausted)
    unknown = semmap.errors.error_for(grpc.StatusCode.DATA_LOSS, "torn page")
    assert type(unknown) is semmap.SemmapError and unknown.code == grpc.StatusCode.DATA_LOSS


class _Failed(grpc.RpcError):
    def __init__(self, code: grpc.StatusCode, details: str) -> None:
        self._code, self._details = code, details

    def code(self) -> grpc.StatusCode:
        return self._code

    def details(self) -> str:
        return self._details


def test_a_call_the_server_cancels_is_unavailable_so_that_retry_loops_retry():
    # gRPC cancels calls that reach a server while it shuts down.
    error = semmap.errors.from_grpc(_Failed(grpc.StatusCode.CANCELLED, "CANCELLED"), "127.0.0.1:50051")
    assert isinstance(error, semmap.Unavailable)
    assert "127.0.0.1:50051" in str(error) and "shutting down" in str(error)


def test_tokens_are_sent_and_refusals_raise_with_the_servers_message(semmapd_binary, tmp_path) -> None:
    (tmp_path / "semmapd.toml").write_text(
        '[auth.tokens]\nreader = { token = "read-only-0123456789", roles = ["read"] }\n')
    server = start_semmapd(semmapd_binary, tmp_path / "guarded", ["--config", str(tmp_path / "semmapd.toml")])
    try:
        with semmap.Client(server.address) as anonymous:
            with pytest.raises(semmap.Unauthenticated) as missing:
                anonymous.objects()
            assert "needs a token" in missing.value.message
        with semmap.Client(server.address, token="read-only-0123456789") as reader:
            assert reader.objects() == []
            with pytest.raises(semmap.PermissionDenied) as denied:
                reader.create_map("lab")
            assert "token 'reader'" in denied.value.message
            with reader.watch() as events:  # streams carry the token too
                events.close()
    finally:
        assert server.stop() == 0
