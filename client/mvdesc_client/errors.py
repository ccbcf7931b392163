"""Typed exceptions carrying the server's stable error code."""

from __future__ import annotations


class MVDescError(Exception):
    """Base class. ``status``: HTTP status (0 when no response); ``code``: the server's error code."""

    def __init__(self, message: str, status: int = 0, code: str = "client_error", retry_after: float | None = None):
        super().__init__(f"{code}: {message}" if code else message)
        self.message = message
        self.status = status
        self.code = code
        self.retry_after = retry_after


class InvalidInput(MVDescError):
    """400, 415 or 422: the request or its files cannot be used (see ``code``)."""


class Unauthorized(MVDescError):
    """401: missing or wrong API key."""


class PayloadTooLarge(MVDescError):
    """413: over a server limit (body size, points, keypoints)."""


class Overloaded(MVDescError):
    """503: the server is busy (after the client's retries)."""


class Timeout(MVDescError):
    """504, or the client's own timeout."""


class ServerError(MVDescError):
    """Other 5xx answers."""


class ConnectionFailed(MVDescError):
    """No answer: connection refused or dropped (after the client's retries)."""


def from_response(status: int, code: str, message: str, retry_after: float | None = None) -> MVDescError:
    if status in (400, 404, 405, 415, 422):
        cls = InvalidInput
    elif status == 401:
        cls = Unauthorized
    elif status == 413:
        cls = PayloadTooLarge
    elif status == 503:
        cls = Overloaded
    elif status == 504:
        cls = Timeout
    elif status >= 500:
        cls = ServerError
    else:
        cls = MVDescError
    return cls(message, status=status, code=code, retry_after=retry_after)
