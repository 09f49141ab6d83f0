"""A small HTTP client for the tests (the standard library only): JSON
requests, and a reader of Server-Sent Events."""

from __future__ import annotations

import http.client
import json
import socket
import ssl
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

from google.protobuf import json_format


@dataclass
class Response:
    status: int
    headers: Dict[str, str]
    body: bytes

    def json(self) -> Any:
        return json.loads(self.body)


class Http:
    """HTTP, or HTTPS with an `ssl.SSLContext` (`tls`)."""

    def __init__(self, address: str, tls: Optional[ssl.SSLContext] = None) -> None:
        self.host, port = address.rsplit(":", 1)
        self.port = int(port)
        self.tls = tls

    def connection(self) -> http.client.HTTPConnection:
        if self.tls is not None:
            return http.client.HTTPSConnection(self.host, self.port, timeout=60, context=self.tls)
        return http.client.HTTPConnection(self.host, self.port, timeout=60)

    def request(self, method: str, path: str, body: Optional[Any] = None, headers: Optional[Dict[str, str]] = None,
                raw_body: Optional[bytes] = None) -> Response:
        connection = self.connection()
        try:
            data = raw_body if raw_body is not None else (json.dumps(body).encode() if body is not None else None)
            connection.request(method, path, body=data, headers=headers or {})
            reply = connection.getresponse()
            return Response(reply.status, {k.lower(): v for k, v in reply.getheaders()}, reply.read())
        finally:
            connection.close()

    def get(self, path: str, **kwargs: Any) -> Response:
        return self.request("GET", path, **kwargs)

    def get_json(self, path: str) -> Any:
        r = self.get(path)
        assert r.status == 200, (path, r.status, r.body)
        assert r.headers["content-type"].startswith("application/json")
        return r.json()

    def events(self, path: str, last_event_id: Optional[str] = None) -> "EventStream":
        return EventStream(self, path, last_event_id)


def as_json(message: Any) -> Any:
    """A gRPC reply as the HTTP API must render it: protobuf's JSON mapping,
    field names as in the .proto, every field present."""
    return json_format.MessageToDict(message, preserving_proto_field_name=True,
                                     including_default_value_fields=True)


@dataclass
class Event:
    name: str
    data: Any
    id: Optional[str]


class EventStream:
    """Reads `text/event-stream` line by line (events, ids, comments)."""

    def __init__(self, http_: Http, path: str, last_event_id: Optional[str]) -> None:
        # A plain socket: http.client drops its socket for close-delimited
        # bodies, and an event stream is one.
        self.sock = socket.create_connection((http_.host, http_.port), timeout=30)
        if http_.tls is not None:
            self.sock = http_.tls.wrap_socket(self.sock, server_hostname=http_.host)
        request = f"GET {path} HTTP/1.1\r\nHost: {http_.host}\r\nAccept: text/event-stream\r\n"
        if last_event_id is not None:
            request += f"Last-Event-ID: {last_event_id}\r\n"
        self.sock.sendall((request + "\r\n").encode())
        self.fp = self.sock.makefile("rb")
        status_line = self.fp.readline().decode()
        self.status = int(status_line.split()[1])
        self.headers: Dict[str, str] = {}
        while True:
            line = self.fp.readline().decode().rstrip("\r\n")
            if not line:
                break
            key, _, value = line.partition(":")
            self.headers[key.strip().lower()] = value.strip()
        self.comments: List[str] = []

    def next(self, timeout_s: float = 30.0) -> Optional[Event]:
        """The next event, or None when the server ended the stream."""
        self.sock.settimeout(timeout_s)
        name, data, event_id = "message", [], None
        while True:
            line = self.fp.readline()
            if not line:
                return None
            text = line.decode().rstrip("\n")
            if text == "":
                if data:
                    return Event(name, json.loads("\n".join(data)), event_id)
                continue
            if text.startswith(":"):
                self.comments.append(text[1:].strip())
                continue
            key, _, value = text.partition(":")
            value = value[1:] if value.startswith(" ") else value
            if key == "event":
                name = value
            elif key == "data":
                data.append(value)
            elif key == "id":
                event_id = value

    def wait_for_comments(self, count: int, timeout_s: float) -> None:
        """Reads until `count` comment lines arrived (events in between are dropped)."""
        deadline = time.monotonic() + timeout_s
        while len(self.comments) < count:
            left = deadline - time.monotonic()
            assert left > 0, f"only {len(self.comments)} of {count} comments within {timeout_s} s"
            self.sock.settimeout(left)
            line = self.fp.readline()
            assert line, "the stream ended"
            text = line.decode().rstrip("\n")
            if text.startswith(":"):
                self.comments.append(text[1:].strip())

    def take(self, count: int, timeout_s: float = 60.0) -> List[Event]:
        events: List[Event] = []
        deadline = time.monotonic() + timeout_s
        while len(events) < count:
            left = deadline - time.monotonic()
            assert left > 0, f"only {len(events)} of {count} events within {timeout_s} s"
            try:
                event = self.next(timeout_s=left)
            except socket.timeout:
                raise AssertionError(f"only {len(events)} of {count} events within {timeout_s} s")
            assert event is not None, f"the stream ended after {len(events)} of {count} events"
            events.append(event)
        return events

    def close(self) -> None:
        self.fp.close()
        self.sock.close()
