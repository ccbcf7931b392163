"""Liveness, readiness and Prometheus metrics (no API key: used by probes and scrapers)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response

from ..deps import ServiceState, get_state
from ..errors import ApiError
from ..schemas import Health, error_responses

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz", response_model=Health, summary="The process is alive")
async def healthz() -> Health:
    return Health(status="ok")


@router.get("/readyz", operation_id="readyz", response_model=Health, summary="The model is loaded",
            responses=error_responses(503))
async def readyz(state: ServiceState = Depends(get_state)) -> Health:
    if state.model is None:
        raise ApiError("not_ready", "the model is not loaded yet")
    return Health(status="ready")


@router.get("/metrics", operation_id="metrics", summary="Prometheus metrics",
            responses={200: {"content": {"text/plain": {}}}}, response_class=Response)
async def metrics(state: ServiceState = Depends(get_state)) -> Response:
    state.metrics.in_system.set(state.pool.in_system if state.pool else 0)
    return Response(state.metrics.render(), media_type="text/plain; version=0.0.4; charset=utf-8")
