"""``create_app(settings)``: the FastAPI application.

The lifespan loads the checkpoint once; every request reads the shared model and never mutates
it. Inference runs in a bounded worker pool (see :mod:`mvdesc_service.pool`).
"""

from __future__ import annotations

import logging
import time
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.formparsers import MultiPartParser
from starlette.routing import Match

from mvdesc import __version__
from mvdesc.checkpoint import LoadedModel, load_model, resolve_checkpoint

from . import errors, openapi
from .deps import ServiceState, get_model, get_state, require_api_key  # noqa: F401  (re-exported)
from .errors import error_response
from .metrics import Metrics
from .pool import InferencePool
from .routers import describe, health, model_info, register
from .settings import Settings

log = logging.getLogger("mvdesc_service")


class BodyTooLarge(StarletteHTTPException):
    def __init__(self, limit: int):
        super().__init__(413, f"the request body is larger than this server's limit of {limit} bytes")


class RequestGuard:
    """Pure ASGI middleware: request-body size limit, multipart check on uploads, metrics.

    Metrics label a request by its route's path template (``routes``: the app's), also for the
    routes FastAPI adds itself (``/openapi.json``, ``/docs``) and for uploads refused before
    routing; only a path no route matches is ``unmatched``."""

    UPLOAD_PATHS = ("/v1/describe", "/v1/register", "/describe", "/register")

    def __init__(self, app, state: ServiceState, routes: list):
        self.app = app
        self.state = state
        self.routes = routes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.state.settings.max_upload_bytes
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        start = time.perf_counter()
        status_holder = {"status": 500}

        async def send_wrapper(message):
            if message["type"] == "http.response.start":
                status_holder["status"] = message["status"]
            await send(message)

        early = None  # (code, message) of a request refused before the app sees it
        if scope["method"] == "POST" and scope["path"] in self.UPLOAD_PATHS:
            ctype = headers.get("content-type", "")
            if not ctype.lower().startswith("multipart/form-data"):
                early = ("unsupported_media_type", f"uploads must be multipart/form-data, got {ctype or 'no content type'!r}")
        length = headers.get("content-length")
        if early is None and length is not None:
            if not length.isdigit():
                early = ("invalid_request", "bad Content-Length header")
            elif int(length) > limit:
                early = ("payload_too_large",
                         f"the request body ({length} bytes) is larger than this server's limit of {limit} bytes")
        seen = 0

        async def receive_limited():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge(limit)
            return message

        try:
            if early is not None:
                scope.setdefault("state", {})["error_code"] = early[0]
                await error_response(*early)(scope, receive, send_wrapper)
            else:
                await self.app(scope, receive_limited, send_wrapper)
        finally:
            self._observe(scope, status_holder["status"], time.perf_counter() - start)

    def route_label(self, scope) -> str:
        """The path template of the route serving ``scope`` (a method mismatch: the path's route)."""
        path = getattr(scope.get("route"), "path", None)  # FastAPI's API routes
        if path is not None:
            return path
        partial = None
        for route in self.routes:  # the plain routes FastAPI adds (/openapi.json, /docs, ...)
            if not hasattr(route, "path"):
                continue
            match, _ = route.matches(scope)
            if match is Match.FULL:
                return route.path
            if match is Match.PARTIAL and partial is None:
                partial = route.path
        if partial is None and scope["path"] in self.UPLOAD_PATHS:  # refused before routing (e.g. 415)
            partial = scope["path"]
        return partial or "unmatched"

    def _observe(self, scope, status: int, seconds: float) -> None:
        path = self.route_label(scope)
        m = self.state.metrics
        m.requests.labels(path, scope["method"], str(status)).inc()
        m.latency.labels(path).observe(seconds)
        code = scope.get("state", {}).get("error_code")
        if status >= 400 and code:
            m.errors.labels(code).inc()


def create_app(settings: Settings | None = None, model: LoadedModel | None = None) -> FastAPI:
    """Build the app. ``model`` skips loading ``settings.checkpoint`` (tests, embedding)."""
    settings = settings or Settings()
    state = ServiceState(settings=settings, metrics=Metrics())
    # The handlers read each upload whole into memory: keep it there while it arrives (Starlette's
    # default spools a file part over 1 MiB to disk and hands every later chunk to a thread).
    # A class setting, so the largest limit of the apps in this process applies.
    MultiPartParser.spool_max_size = max(MultiPartParser.spool_max_size, settings.max_upload_bytes)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if settings.torch_threads:
            import torch

            torch.set_num_threads(settings.torch_threads)
        loaded = model
        if loaded is None:
            # MVDESC_CHECKPOINT, else the package's bundled default; NoCheckpoint (no_checkpoint) says how to give one
            path = resolve_checkpoint(settings.checkpoint or None)
            t0 = time.perf_counter()
            loaded = load_model(path, device=settings.device)
            log.info("loaded %s from %s in %.1f s", loaded.model_id, path, time.perf_counter() - t0)
        if settings.warm_up:  # before the model is published: ready means the first request is fast
            from mvdesc.inference import DescribeOptions, warm_up

            options = DescribeOptions(device=settings.device, precision=settings.precision, engine=settings.engine)
            log.info("warmed up in %.1f s", warm_up(loaded, options))
        state.model = loaded
        state.pool = InferencePool(settings.workers, settings.queue_size, settings.request_timeout_s)
        state.metrics.ready.set(1)
        try:
            yield
        finally:
            state.metrics.ready.set(0)
            pool, state.pool = state.pool, None
            pool.shutdown()

    app = FastAPI(
        title="mvdesc",
        version=__version__,
        summary="Learned multi-view descriptors and registration for 3D point clouds (metres).",
        lifespan=lifespan,
        # text fields up to the body limit reach the handlers, which apply their own limits
        # (a long keypoint list is a 413 too_many_keypoints, not Starlette's 400)
        form_limits={"max_part_size": settings.max_upload_bytes},
    )
    app.state.service = state
    errors.install(app)
    openapi.install(app, settings)
    app.add_middleware(RequestGuard, state=state, routes=app.router.routes)
    app.include_router(health.router)
    protected = [Depends(require_api_key)]
    app.include_router(model_info.router, dependencies=protected)
    app.include_router(describe.router, dependencies=protected)
    app.include_router(register.router, dependencies=protected)
    return app

