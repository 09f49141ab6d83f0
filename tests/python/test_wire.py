"""semmapd against a client that speaks raw HTTP/2 (python3-h2), as a hostile
client would: what gRPC's own clients never send."""

from __future__ import annotations

import select
import socket
import struct
import time
from pathlib import Path
from typing import Optional, Tuple

import pytest

import h2.config
import h2.connection
import h2.events

from support import start_semmapd

MAX_MESSAGE_BYTES = 1 << 20  # so that gRPC's memory (4 x this by default) is small


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS for process {pid}")


class RawGrpcStream:
    """One HTTP/2 connection with one gRPC call on stream 1."""

    def __init__(self, address: str, path: str):
        host, port = address.rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=10)
        self.conn = h2.connection.H2Connection(h2.config.H2Configuration(client_side=True))
        self.conn.initiate_connection()
        self.conn.send_headers(1, [(":method", "POST"), (":scheme", "http"), (":path", path),
                                   (":authority", address), ("content-type", "application/grpc"),
                                   ("te", "trailers")])
        self.flush()
        self.ended: Optional[str] = None  # how the server ended the call, once it has
        self.headers: dict = {}
        self.received = b""  # the reply messages' bytes

    def flush(self) -> None:
        self.sock.sendall(self.conn.data_to_send())

    def poll(self, timeout_s: float) -> None:
        """Reads what the server sent within timeout_s (window updates, replies, resets)."""
        if not select.select([self.sock], [], [], timeout_s)[0]:
            return
        data = self.sock.recv(1 << 16)
        if not data:
            self.ended = self.ended or "connection closed"
            return
        for event in self.conn.receive_data(data):
            if isinstance(event, h2.events.StreamReset):
                self.ended = f"stream reset (HTTP/2 error {event.error_code})"
            elif isinstance(event, (h2.events.ResponseReceived, h2.events.TrailersReceived)):
                self.headers.update({k.decode(): v.decode() for k, v in event.headers})
                if "grpc-status" in self.headers:
                    self.ended = f"grpc-status {self.headers['grpc-status']}"
            elif isinstance(event, h2.events.DataReceived):
                self.received += event.data
                self.conn.acknowledge_received_data(event.flow_controlled_length, event.stream_id)
            elif isinstance(event, h2.events.ConnectionTerminated):
                self.ended = "GOAWAY"
        self.flush()

    def send(self, data: bytes, deadline_s: float) -> int:
        """Sends data as the flow-control window allows; returns the bytes sent before the call ended."""
        sent = 0
        deadline = time.monotonic() + deadline_s
        while sent < len(data) and self.ended is None and time.monotonic() < deadline:
            window = min(self.conn.local_flow_control_window(1), self.conn.max_outbound_frame_size)
            if window > 0:
                self.conn.send_data(1, data[sent:sent + window])
                sent += window
                self.flush()
            self.poll(0.0 if window > 0 else 0.05)
        return min(sent, len(data))

    def close(self) -> None:
        self.sock.close()


def health_check(address: str) -> Tuple[str, dict]:
    """A unary grpc.health.v1 Check over raw HTTP/2: how the call ended and its headers."""
    call = RawGrpcStream(address, "/grpc.health.v1.Health/Check")
    call.conn.send_data(1, struct.pack(">BI", 0, 0), end_stream=True)
    call.flush()
    deadline = time.monotonic() + 10
    while call.ended is None and time.monotonic() < deadline:
        call.poll(0.1)
    call.close()
    return call.ended or "no answer", call.headers


@pytest.fixture
def small_server(semmapd_binary: str, tmp_path: Path):
    process = start_semmapd(semmapd_binary, tmp_path, [f"--server.max_message_bytes={MAX_MESSAGE_BYTES}"])
    yield process
    assert process.stop() == 0, process.log()


def test_a_message_announcing_more_than_it_sends_is_cut_off_at_grpcs_memory_bound(small_server):
    # The 5-byte gRPC prefix announces 4 GiB; gRPC 1.51 checks max_message_bytes only once a message is
    # complete, so without the memory bound (server.grpc_memory_bytes) it buffered all that was sent.
    pid = small_server.process.pid
    before = rss_bytes(pid)
    attack = RawGrpcStream(small_server.address, "/semmap.v1.IngestService/Ingest")
    offered = 64 * MAX_MESSAGE_BYTES
    sent = attack.send(struct.pack(">BI", 0, 0xFFFFFF00) + bytes(offered), deadline_s=60)
    held = rss_bytes(pid) - before
    attack.close()
    memory_bound = 4 * MAX_MESSAGE_BYTES
    assert attack.ended is not None, f"all {sent} bytes were taken without an error (RSS +{held >> 20} MiB)"
    assert attack.ended == "stream reset (HTTP/2 error 11)", attack.ended  # ENHANCE_YOUR_CALM: gRPC's memory bound
    assert sent < offered // 2, f"{sent >> 20} MiB were taken before the stream ended ({attack.ended})"
    assert held < memory_bound + (16 << 20), f"RSS grew by {held >> 20} MiB"
    # The server goes on answering.
    ended, headers = health_check(small_server.address)
    assert ended == "grpc-status 0", (ended, headers)


def test_a_largest_message_still_gets_through(small_server):
    # Just under max_message_bytes: within the memory bound, so it reaches Ingest, which answers with a
    # reply message (it is no IngestRequest: the reply says INVALID_ARGUMENT, and the stream goes on).
    call = RawGrpcStream(small_server.address, "/semmap.v1.IngestService/Ingest")
    body = b"\x0a" + b"\xff" * 3 + b"\x7f" + bytes(MAX_MESSAGE_BYTES - 1024)
    sent = call.send(struct.pack(">BI", 0, len(body)) + body, deadline_s=30)
    assert sent == len(body) + 5, call.ended
    deadline = time.monotonic() + 10
    while len(call.received) < 5 and call.ended is None and time.monotonic() < deadline:
        call.poll(0.1)
    call.close()
    assert call.ended is None, (call.ended, call.headers)
    assert len(call.received) >= 5, "no reply message"
    _, length = struct.unpack(">BI", call.received[:5])
    assert length > 0
