"""Shared state and request dependencies (as the FastAPI project template's ``deps.py``).

The app (:mod:`mvdesc_service.app`) creates the :class:`ServiceState`; the routers read it
through these dependencies, so neither imports the other. They are ``async`` because they never
block: FastAPI runs a plain ``def`` dependency on its thread pool, a hop per dependency per request.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass, field

from fastapi import Request

from mvdesc.checkpoint import LoadedModel

from .cloud_cache import CloudCache
from .errors import ApiError
from .metrics import Metrics
from .pool import InferencePool
from .settings import Settings


@dataclass
class ServiceState:
    """Shared by all requests; set up and torn down by the lifespan (which may run again)."""

    settings: Settings
    metrics: Metrics
    pool: InferencePool | None = None
    model: LoadedModel | None = None
    clouds: CloudCache = field(init=False)

    def __post_init__(self) -> None:
        self.clouds = CloudCache(self.settings.cloud_cache_bytes, self.metrics)


def state_of(request: Request) -> ServiceState:
    return request.app.state.service


async def get_state(request: Request) -> ServiceState:
    return state_of(request)


async def get_model(request: Request) -> LoadedModel:
    """The loaded model (override in tests with ``app.dependency_overrides[get_model]``)."""
    state = state_of(request)
    if state.model is None:
        raise ApiError("not_ready", "the model is not loaded yet")
    return state.model


async def require_api_key(request: Request) -> None:
    """When API keys are configured, the model and upload endpoints need one; compared in constant time."""
    keys = state_of(request).settings.api_keys
    if not keys:
        return
    given = request.headers.get("x-api-key", "")
    auth = request.headers.get("authorization", "")
    if not given and auth.lower().startswith("bearer "):
        given = auth[7:].strip()
    ok = False
    for key in keys:  # no early exit: the time does not depend on which key matched
        ok |= hmac.compare_digest(given.encode(), key.encode())
    if not ok:
        raise ApiError("unauthorized", "missing or wrong API key (send 'Authorization: Bearer <key>' or 'X-API-Key')",
                       headers={"WWW-Authenticate": "Bearer"})
