"""Helpers shared by the upload endpoints."""

from __future__ import annotations

import io
import time
from typing import Any, Callable

import numpy as np
from fastapi import Request, UploadFile
from fastapi.responses import Response

from mvdesc.ops.radii import scale_warning

from ..deps import ServiceState
from ..errors import ApiError
from ..pool import Overloaded

NPY = "application/x-npy"
# the error statuses an upload endpoint can answer (see errors.STATUS)
UPLOAD_ERRORS = (400, 401, 413, 415, 422, 503, 504)


def body_rules(keywords: dict[str, Any]) -> dict[str, Any]:
    """``openapi_extra`` adding JSON-schema keywords to an operation's multipart body (rules the
    handler checks itself; :mod:`mvdesc_service.openapi` merges them into the body's schema)."""
    return {"requestBody": {"content": {"multipart/form-data": {"schema": keywords}}}}


async def run_job(state: ServiceState, fn: Callable[..., Any], *args: Any) -> Any:
    if state.pool is None:
        raise ApiError("not_ready", "the server is starting or stopping")
    try:
        return await state.pool.run(fn, *args)
    except Overloaded as exc:
        raise ApiError("overloaded", f"server busy: {exc}; retry later",
                       headers={"Retry-After": str(state.settings.retry_after_s)}) from None


async def read_upload(upload: UploadFile) -> bytes:
    """The upload's bytes (checked by the library's reader in the worker)."""
    return await upload.read()


def wants_npy(request: Request) -> bool:
    return NPY in request.headers.get("accept", "")


def npy_response(array: np.ndarray, headers: dict[str, str]) -> Response:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array, dtype=np.float32), allow_pickle=False)
    return Response(buf.getvalue(), media_type=NPY, headers=headers)


def cloud_warnings(points: np.ndarray, what: str) -> list[str]:
    w = scale_warning(points)
    return [f"{what}: {w}"] if w else []


def ms(seconds: float) -> float:
    return round(1000.0 * seconds, 2)


class Timer:
    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.marks: dict[str, float] = {}
        self._last = self.t0

    def mark(self, name: str) -> None:
        now = time.perf_counter()
        self.marks[name] = ms(now - self._last)
        self._last = now

    def result(self, **extra: float) -> dict[str, float]:
        out = dict(self.marks)
        out.update(extra)
        out["total"] = ms(time.perf_counter() - self.t0)
        return out
