"""Errors of the granq client: one exception per gRPC status granqd answers with.

Each carries granqd's own message (for INVALID_ARGUMENT: every bad field, its value and the
allowed range) and the gRPC status code.
"""

import grpc


class GranqError(Exception):
    """A call to granqd failed; ``code`` is the grpc.StatusCode, ``str(e)`` granqd's message."""

    def __init__(self, message, code=None):
        super().__init__(message)
        self.code = code


class InvalidArgument(GranqError):
    """The request (a spec, an id, a page token) was refused: the message names the field."""


class NotFound(GranqError):
    """No run or study with that id."""


class PermissionDenied(GranqError):
    """The run or study belongs to another user, or the token is missing or revoked."""


class ResourceExhausted(GranqError):
    """A quota or limit of the node (queued runs, particles, streams, free space)."""


class FailedPrecondition(GranqError):
    """Not possible now: the run has ended already, or has no g(r) or snapshot yet."""


class Unavailable(GranqError):
    """granqd cannot be reached."""


_BY_CODE = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.PERMISSION_DENIED: PermissionDenied,
    grpc.StatusCode.UNAUTHENTICATED: PermissionDenied,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
}


def from_rpc_error(error):
    """The GranqError for a grpc.RpcError, with granqd's message."""
    code = error.code() if hasattr(error, "code") else None
    details = error.details() if hasattr(error, "details") else str(error)
    return _BY_CODE.get(code, GranqError)(details, code)
