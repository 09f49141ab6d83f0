"""Errors of the semmap client: the server's gRPC status as an exception.

Every call of :class:`semmap.Client` raises a :class:`SemmapError` (or one of
its subclasses, chosen by the gRPC status code) carrying the server's code
and message unchanged, e.g. ``NotFound: map 'kitchen' does not exist``.
Errors found before anything is sent (a bad argument type, both of two
exclusive arguments) are raised as :class:`InvalidArgument`, which is also a
:class:`ValueError`.
"""

from __future__ import annotations

from typing import Dict, Optional, Type

import grpc

__all__ = [
    "SemmapError",
    "InvalidArgument",
    "NotFound",
    "AlreadyExists",
    "FailedPrecondition",
    "ResourceExhausted",
    "OutOfRange",
    "Unavailable",
    "DeadlineExceeded",
    "Cancelled",
    "Unimplemented",
    "Internal",
    "Unauthenticated",
    "PermissionDenied",
    "error_for",
    "from_grpc",
]


class SemmapError(Exception):
    """A call failed; ``code`` is the gRPC status code, ``message`` the server's text."""

    default_code: grpc.StatusCode = grpc.StatusCode.UNKNOWN

    def __init__(self, message: str, code: Optional[grpc.StatusCode] = None) -> None:
        super().__init__(message)
        self.code: grpc.StatusCode = code if code is not None else self.default_code
        self.message: str = message

    def __str__(self) -> str:
        return f"{self.code.name}: {self.message}"


class InvalidArgument(SemmapError, ValueError):
    """The request was malformed, e.g. ``min_likelihood`` outside [0, 1]."""

    default_code = grpc.StatusCode.INVALID_ARGUMENT


class NotFound(SemmapError, LookupError):
    """The map or object does not exist."""

    default_code = grpc.StatusCode.NOT_FOUND


class AlreadyExists(SemmapError):
    """A map of that name exists already."""

    default_code = grpc.StatusCode.ALREADY_EXISTS


class FailedPrecondition(SemmapError):
    """The server cannot do this in its current state (e.g. a backup without a database)."""

    default_code = grpc.StatusCode.FAILED_PRECONDITION


class ResourceExhausted(SemmapError):
    """The server ran out of something: disk space, a message size limit."""

    default_code = grpc.StatusCode.RESOURCE_EXHAUSTED


class OutOfRange(SemmapError):
    """The change history no longer reaches back to the requested version or time."""

    default_code = grpc.StatusCode.OUT_OF_RANGE


class Unavailable(SemmapError):
    """The server cannot be reached or is shutting down; the message names its address."""

    default_code = grpc.StatusCode.UNAVAILABLE


class DeadlineExceeded(SemmapError, TimeoutError):
    """The server did not answer within the client's timeout."""

    default_code = grpc.StatusCode.DEADLINE_EXCEEDED


class Cancelled(SemmapError):
    """The call was cancelled by this client (another of its threads closed it).

    A call the server cancels is :class:`Unavailable`: gRPC cancels calls
    that reach a server while it shuts down, and a retry loop should retry."""

    default_code = grpc.StatusCode.CANCELLED


class Unimplemented(SemmapError):
    """The server does not implement this call (an older semmapd)."""

    default_code = grpc.StatusCode.UNIMPLEMENTED


class Unauthenticated(SemmapError):
    """The server wants a token (``Client(token=...)`` or SEMMAP_TOKEN), or does not know the one sent."""

    default_code = grpc.StatusCode.UNAUTHENTICATED


class PermissionDenied(SemmapError):
    """The token is valid but lacks the role for the call (read, ingest or admin)."""

    default_code = grpc.StatusCode.PERMISSION_DENIED


class Internal(SemmapError):
    """The server failed in a way the caller cannot fix."""

    default_code = grpc.StatusCode.INTERNAL


_BY_CODE: Dict[grpc.StatusCode, Type[SemmapError]] = {
    cls.default_code: cls
    for cls in (
        InvalidArgument,
        NotFound,
        AlreadyExists,
        FailedPrecondition,
        ResourceExhausted,
        OutOfRange,
        Unavailable,
        DeadlineExceeded,
        Cancelled,
        Unimplemented,
        Internal,
        Unauthenticated,
        PermissionDenied,
    )
}


def error_for(code: grpc.StatusCode, message: str) -> SemmapError:
    """The exception for a status code (:class:`SemmapError` itself for codes without a subclass)."""
    return _BY_CODE.get(code, SemmapError)(message, code)


def from_grpc(error: grpc.RpcError, server: str) -> SemmapError:
    """Converts a failed gRPC call into a :class:`SemmapError`.

    UNAVAILABLE and DEADLINE_EXCEEDED messages name ``server``, the address
    the client was connecting to, since they are about reaching it. A
    CANCELLED call is the server's doing (this client raises its own
    cancels itself), so it is :class:`Unavailable` too.
    """
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    details = (error.details() if hasattr(error, "details") else None) or ""
    if code == grpc.StatusCode.UNAVAILABLE:
        message = f"semmapd at {server}: {details}" if details else f"cannot reach semmapd at {server}"
    elif code == grpc.StatusCode.DEADLINE_EXCEEDED:
        message = f"semmapd at {server} did not answer in time: {details}"
    elif code == grpc.StatusCode.CANCELLED:
        # This client's own cancels are raised where it makes them; one that
        # reaches here is the server's (it was shutting down).
        return Unavailable(f"semmapd at {server} cancelled the call (it is shutting down; retry): {details}")
    else:
        message = details or f"gRPC status {code.name}"
    return error_for(code, message)
