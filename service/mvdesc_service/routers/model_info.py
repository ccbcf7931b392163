"""``GET /v1/model``: what the server is running."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from mvdesc.checkpoint import LoadedModel
from mvdesc.engines.selection import resolve_for

from ..deps import ServiceState, get_model, get_state
from ..schemas import ModelInfo, ModelRef, error_responses

router = APIRouter(prefix="/v1", tags=["model"])


def model_ref(lm: LoadedModel) -> ModelRef:
    return ModelRef(id=lm.model_id, sha256=lm.sha256)


@router.get("/model", operation_id="model_info", response_model=ModelInfo,
            summary="Model config, learned viewpoints and checkpoint metadata", responses=error_responses(401, 503))
async def model_info(state: ServiceState = Depends(get_state), lm: LoadedModel = Depends(get_model)) -> ModelInfo:
    r = lm.model.renderer
    rho, phi, theta = (t.detach().cpu().tolist() for t in r.clamped_viewpoints())
    settings = state.settings
    engine, precision = resolve_for(lm.model, settings.engine, settings.precision, settings.device)
    return ModelInfo(
        model=model_ref(lm), config=lm.model.cfg.to_dict(),
        viewpoints={"rho": rho, "phi": phi, "theta": theta, "up": r.up.detach().cpu().tolist()},
        meta=lm.meta, device=settings.device, precision=settings.precision,
        engine=engine, network_precision=precision,
    )
