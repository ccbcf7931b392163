"""One error shape for every failure: ``{"error": {"code": "...", "message": "..."}}``.

Stable codes and their HTTP statuses are listed in :data:`STATUS`; anything else a handler
raises is a bug and is reported as 500 ``internal_error`` (never with a traceback).
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from mvdesc.errors import InputError
from mvdesc.inference import DeadlineExceeded

log = logging.getLogger("mvdesc_service")

STATUS: dict[str, int] = {
    # 400: the upload cannot be parsed (its header and body disagree, values are not numbers, ...)
    "ply_malformed": 400,
    "pcd_malformed": 400,
    "xyz_malformed": 400,
    "pts_malformed": 400,
    "cloud_unreadable": 400,
    "invalid_json": 400,
    # 401
    "unauthorized": 401,
    # 404 / 405
    "not_found": 404,
    "method_not_allowed": 405,
    # 413: over a configured limit
    "payload_too_large": 413,
    "too_many_points": 413,
    "too_many_keypoints": 413,
    # 415: not multipart, a .ply upload that is not PLY, or no cloud format the server reads
    "unsupported_media_type": 415,
    "cloud_not_ply": 415,
    "cloud_bad_format": 415,
    # 422: well-formed but unusable input
    "invalid_request": 422,
    "cloud_empty": 422,
    "cloud_nonfinite": 422,
    "cloud_extent": 422,
    "cloud_bad_shape": 422,
    "ply_unsupported_properties": 422,
    "normals_invalid": 422,
    "normals_bad_shape": 422,
    "keypoints_invalid": 422,
    "keypoints_empty": 422,
    "keypoints_bad_shape": 422,
    "keypoints_bad_dtype": 422,
    "keypoint_out_of_range": 422,
    "keypoint_duplicate": 422,
    "bad_parameter": 422,
    "device_unavailable": 422,
    # 503 / 504
    "overloaded": 503,
    "not_ready": 503,
    "timeout": 504,
    "internal_error": 500,
}


class ApiError(Exception):
    """An error with a stable code; the status comes from :data:`STATUS`."""

    def __init__(self, code: str, message: str, headers: dict[str, str] | None = None):
        super().__init__(message)
        if code not in STATUS:
            raise ValueError(f"unknown error code {code!r}")
        self.code = code
        self.message = message
        self.status = STATUS[code]
        self.headers = headers or {}


def error_response(code: str, message: str, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"error": {"code": code, "message": message}}, status_code=STATUS[code], headers=headers)


def from_input_error(exc: InputError) -> ApiError:
    code = exc.code if exc.code in STATUS else "bad_parameter"
    return ApiError(code, exc.message)


def _http_code(status: int) -> str:
    return {401: "unauthorized", 404: "not_found", 405: "method_not_allowed", 413: "payload_too_large",
            415: "unsupported_media_type"}.get(status, "invalid_request" if status < 500 else "internal_error")


def install(app: FastAPI) -> None:
    """Register the exception handlers that turn every failure into the one error shape."""

    @app.exception_handler(ApiError)
    async def _api(request: Request, exc: ApiError):
        request.state.error_code = exc.code
        return error_response(exc.code, exc.message, exc.headers)

    @app.exception_handler(InputError)
    async def _input(request: Request, exc: InputError):
        err = from_input_error(exc)
        request.state.error_code = err.code
        return error_response(err.code, err.message)

    @app.exception_handler(DeadlineExceeded)
    async def _deadline(request: Request, exc: DeadlineExceeded):
        request.state.error_code = "timeout"
        return error_response("timeout", str(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        parts = []
        for e in exc.errors()[:5]:
            where = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
            parts.append(f"{where}: {e.get('msg')}")
        request.state.error_code = "invalid_request"
        return error_response("invalid_request", "; ".join(parts) or "invalid request")

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = _http_code(exc.status_code)
        request.state.error_code = code
        return JSONResponse({"error": {"code": code, "message": str(exc.detail)}}, status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        request.state.error_code = "internal_error"
        return error_response("internal_error", "internal server error (logged)")
