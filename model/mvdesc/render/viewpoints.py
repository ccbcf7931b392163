"""Initial viewpoints for each viewpoint rule (``RenderConfig.viewpoints``).

* ``learned``  -- uniform random in the allowed ranges (seeded), then trained (paper).
* ``random``   -- the same draw, kept fixed (paper's ablation).
* ``orbit``    -- rho = 0.3 m, phi = pi/6, theta every 2 pi / V (every pi/4 for 8 views).
* ``clustered``-- LMVCNN rule: 150 directions spread over the upper hemisphere, k-medoids
  into ``V/3`` directions, each seen from 0.3, 0.6 and 0.9 m (9 views for 3 directions).

All return ``(rho, phi, theta)`` as float32 tensors of shape (V,), metres and radians.
"""

from __future__ import annotations

import math

import torch

from ..config import RenderConfig

HEMISPHERE_SAMPLES = 150
CLUSTER_DISTANCES = (0.3, 0.6, 0.9)


def hemisphere_directions(n: int = HEMISPHERE_SAMPLES) -> torch.Tensor:
    """``n`` near-uniform unit directions with z > 0 (Fibonacci spiral), (n, 3) float64."""
    i = torch.arange(n, dtype=torch.float64)
    z = 1.0 - (i + 0.5) / n  # uniform in (0, 1): equal-area bands of the hemisphere
    r = torch.sqrt(1.0 - z * z)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    a = golden * i
    return torch.stack((r * torch.cos(a), r * torch.sin(a), z), dim=1)


def k_medoids(points: torch.Tensor, k: int, iters: int = 100) -> torch.Tensor:
    """Deterministic k-medoids on angular distance. ``points``: (n, 3) unit -> (k,) indices.

    Initialised by farthest-point sampling from the point nearest the pole, then alternates
    assignment and medoid update until the medoids stop changing.
    """
    dist = (1.0 - points @ points.T).clamp(min=0)
    n = points.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k must be in [1, {n}]")
    medoids = [int(torch.argmax(points[:, 2]))]
    while len(medoids) < k:
        medoids.append(int(torch.argmax(dist[:, medoids].min(dim=1).values)))
    med = torch.tensor(medoids)
    for _ in range(iters):
        assign = dist[:, med].argmin(dim=1)
        new = med.clone()
        for c in range(k):
            members = (assign == c).nonzero(as_tuple=True)[0]
            if members.numel():
                cost = dist[members][:, members].sum(dim=1)
                new[c] = members[cost.argmin()]
        if torch.equal(new, med):
            break
        med = new
    return med


def initial_viewpoints(cfg: RenderConfig) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    v = cfg.num_views
    if cfg.viewpoints in ("learned", "random"):
        g = torch.Generator().manual_seed(cfg.init_seed)

        def uniform(lo_hi: tuple[float, float]) -> torch.Tensor:
            lo, hi = lo_hi
            return (lo + (hi - lo) * torch.rand(v, generator=g, dtype=torch.float64)).float()

        rho = uniform(cfg.rho_range)
        phi = uniform(cfg.phi_range)
        theta = uniform(cfg.theta_range)
        return rho, phi, theta
    if cfg.viewpoints == "orbit":
        rho = torch.full((v,), 0.3, dtype=torch.float64)
        phi = torch.full((v,), math.pi / 6.0, dtype=torch.float64)
        theta = torch.arange(v, dtype=torch.float64) * (2.0 * math.pi / v)
        return rho.float(), phi.float(), theta.float()
    if cfg.viewpoints == "clustered":
        dirs = hemisphere_directions()
        med = dirs[k_medoids(dirs, v // len(CLUSTER_DISTANCES))]
        phi = torch.acos(med[:, 2].clamp(-1, 1))
        theta = torch.remainder(torch.atan2(med[:, 1], med[:, 0]), 2.0 * math.pi)
        rhos = torch.tensor(CLUSTER_DISTANCES, dtype=torch.float64)
        rho = rhos.repeat(med.shape[0])
        phi = phi.repeat_interleave(len(CLUSTER_DISTANCES))
        theta = theta.repeat_interleave(len(CLUSTER_DISTANCES))
        return rho.float(), phi.float(), theta.float()
    raise ValueError(f"unknown viewpoint rule {cfg.viewpoints!r}")  # pragma: no cover
