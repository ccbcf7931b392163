"""Service settings, read from ``MVDESC_*`` environment variables (pydantic-settings)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class Settings(BaseSettings):
    """Every field can be set as ``MVDESC_<NAME>`` (e.g. ``MVDESC_CHECKPOINT``)."""

    model_config = SettingsConfigDict(env_prefix="MVDESC_", extra="ignore")

    checkpoint: str = Field("", description="mvdesc .safetensors file, the published weights folder or a bundled "
                                            "checkpoint's name (default, local-frame, upright); empty: the package's bundled "
                                            "default checkpoint, when it has one")
    device: Literal["cpu", "cuda"] = "cpu"
    precision: Literal["auto", "fp32", "bf16", "int8"] = "auto"
    engine: Literal["auto", "torch", "openvino"] = "auto"
    host: str = "127.0.0.1"
    port: int = 8000

    # limits (bad or oversized input gets a 4xx, never a crash)
    max_upload_mb: float = Field(64.0, gt=0, description="largest request body, MiB")
    max_points: int = Field(2_000_000, gt=0, description="largest cloud accepted, points")
    max_keypoints: int = Field(5_000, gt=0, description="most keypoints per cloud per request")
    default_register_keypoints: int = Field(1_000, gt=0)
    cloud_cache_mb: float = Field(256.0, ge=0, description="bound of the cache of prepared describe uploads (keyed by "
                                                           "the bytes' SHA-256), MiB; 0 disables it")

    # load: a bounded pool of inference workers with a bounded queue in front of it
    workers: int = Field(1, ge=1, description="inference threads running at once")
    queue_size: int = Field(8, ge=0, description="requests allowed to wait for a worker; beyond it: 503")
    request_timeout_s: float = Field(600.0, gt=0, description="per-request limit on inference time")
    retry_after_s: int = Field(5, ge=1, description="Retry-After sent with 503")
    torch_threads: int = Field(0, ge=0, description="torch intra-op threads (0: torch's default)")
    warm_up: bool = Field(True, description="describe a small generated cloud before reporting ready, so the first "
                                            "request costs what later ones do (kernels, network export)")

    # auth: when keys are set, /v1/* needs 'Authorization: Bearer <key>' or 'X-API-Key: <key>'
    api_keys: Annotated[list[str], NoDecode] = Field(default_factory=list)

    @field_validator("api_keys", mode="before")
    @classmethod
    def _split_keys(cls, v):
        if isinstance(v, str):
            return [k.strip() for k in v.split(",") if k.strip()]
        return v

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def cloud_cache_bytes(self) -> int:
        return int(self.cloud_cache_mb * 1024 * 1024)
