"""Training losses (doc sections 1 and 4). Not imported by the network or inference code."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .render.renderer import MultiViewRenderer

METRIC_LOSSES = ("batch_hard", "info_nce")  # the names descriptor_loss accepts


def pairwise_distances(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Euclidean distances (n, m) between rows of ``a`` (n, D) and ``b`` (m, D); the squared
    distance is clamped at ``eps`` before the root so the gradient stays finite."""
    sq = (a * a).sum(1, keepdim=True) + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return sq.clamp(min=eps).sqrt()


def batch_hard_triplet_loss(anchors: torch.Tensor, positives: torch.Tensor, margin: float = 1.0) -> torch.Tensor:
    """``mean_i relu(margin + D_ii - min_{j != i} D_ij)`` with ``D = pairwise_distances(anchors,
    positives)``: row ``i`` of both inputs is a matching pair; every other row is a negative."""
    if anchors.shape != positives.shape or anchors.shape[0] < 2:
        raise ValueError("need matching (n, D) anchors and positives with n >= 2")
    d = pairwise_distances(anchors, positives)
    n = d.shape[0]
    pos = d.diagonal()
    eye = torch.eye(n, dtype=torch.bool, device=d.device)
    neg = d.masked_fill(eye, float("inf")).min(dim=1).values
    return F.relu(margin + pos - neg).mean()


def info_nce_loss(anchors: torch.Tensor, positives: torch.Tensor, temperature: float = 0.1) -> torch.Tensor:
    """Symmetric InfoNCE on unit descriptors: cross-entropy of ``cos(a_i, p_j) / temperature``
    with target ``j = i``, averaged over both directions (anchors -> positives and back).

    Every negative of the batch contributes gradient, weighted by its softmax share, so the
    loss has no flat collapsed optimum: all descriptors equal gives ``log(n)``, the maximum
    of a random embedding, not a minimum. A warm-up loss for training from scratch, where
    batch-hard mining can fall into the collapsed solution (pos = neg = 0, loss = margin)."""
    if anchors.shape != positives.shape or anchors.shape[0] < 2:
        raise ValueError("need matching (n, D) anchors and positives with n >= 2")
    if temperature <= 0:
        raise ValueError("temperature must be > 0")
    logits = anchors @ positives.T / temperature
    target = torch.arange(logits.shape[0], device=logits.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


def descriptor_loss(name: str, anchors: torch.Tensor, positives: torch.Tensor, margin: float,
                    temperature: float) -> torch.Tensor:
    """The metric loss a training config names: ``batch_hard`` (published) or ``info_nce``."""
    if name == "batch_hard":
        return batch_hard_triplet_loss(anchors, positives, margin)
    if name == "info_nce":
        return info_nce_loss(anchors, positives, temperature)
    raise ValueError(f"unknown loss {name!r}; known: {', '.join(METRIC_LOSSES)}")


def viewpoint_range_loss(renderer: MultiViewRenderer) -> torch.Tensor:
    """``L_OV = sum_{x in (theta, phi, rho)} mean_k relu(|x_k - (a+b)/2| - (b-a)/2)`` on the
    raw (unclamped) viewpoint parameters, ``[a, b]`` their allowed ranges."""
    c = renderer.cfg
    total = renderer.rho.new_zeros(())
    for value, (lo, hi) in ((renderer.theta, c.theta_range), (renderer.phi, c.phi_range), (renderer.rho, c.rho_range)):
        total = total + F.relu((value - (lo + hi) / 2.0).abs() - (hi - lo) / 2.0).mean()
    return total


def distill_loss(student: torch.Tensor, teacher: torch.Tensor, temperature: float, relational_weight: float) -> tuple[torch.Tensor, dict]:
    """(B, D) unit student and teacher descriptors -> the loss and its parts: mean(1 - cos) and the
    KL divergence of the softmaxed similarities to the batch's teacher descriptors (teacher's from
    the student's)."""
    cos = (student * teacher).sum(1)
    cos_loss = (1.0 - cos).mean()
    log_s = F.log_softmax(student @ teacher.T / temperature, dim=1)
    log_t = F.log_softmax(teacher @ teacher.T / temperature, dim=1)
    rel = (log_t.exp() * (log_t - log_s)).sum(1).mean()
    loss = cos_loss + relational_weight * rel
    top1 = (log_s.argmax(1) == torch.arange(len(student), device=student.device)).float().mean()
    stats = {"loss": loss.item(), "cos": cos.mean().item(), "relational": rel.item(), "top1": top1.item()}
    return loss, stats
