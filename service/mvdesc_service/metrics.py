"""Prometheus metrics, in a registry owned by one app (no process-global state)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

LATENCY_BUCKETS = (0.01, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter("mvdesc_requests", "HTTP requests by route, method and status",
                                ["route", "method", "status"], registry=self.registry)
        self.latency = Histogram("mvdesc_request_duration_seconds", "Request latency by route", ["route"],
                                 buckets=LATENCY_BUCKETS, registry=self.registry)
        self.keypoints = Counter("mvdesc_keypoints_described", "Keypoints described", registry=self.registry)
        self.errors = Counter("mvdesc_errors", "Error responses by error code", ["code"], registry=self.registry)
        self.in_system = Gauge("mvdesc_inference_jobs", "Inference jobs running or queued", registry=self.registry)
        self.cloud_cache_hits = Counter("mvdesc_cloud_cache_hits", "Cloud uploads found prepared in the cache",
                                        registry=self.registry)
        self.cloud_cache_misses = Counter("mvdesc_cloud_cache_misses", "Cloud uploads prepared (not in the cache)",
                                          registry=self.registry)
        self.cloud_cache_evictions = Counter("mvdesc_cloud_cache_evictions", "Prepared clouds dropped to fit the bound",
                                             registry=self.registry)
        self.cloud_cache_bytes = Gauge("mvdesc_cloud_cache_bytes", "Approximate bytes held by the cloud cache",
                                       registry=self.registry)
        self.cloud_cache_entries = Gauge("mvdesc_cloud_cache_entries", "Prepared clouds in the cache", registry=self.registry)
        self.ready = Gauge("mvdesc_model_loaded", "1 when the model is loaded", registry=self.registry)

    def render(self) -> bytes:
        return generate_latest(self.registry)
