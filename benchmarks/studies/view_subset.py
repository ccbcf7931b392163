"""A checkpoint with a subset of another's learned viewpoints, nothing else changed (no training):
the starting point of a model with fewer views (docs/results.md, "Four views instead of eight").

    python -m benchmarks.studies.view_subset --views 6,0,2,3 --out v4a.safetensors [--checkpoint C]
"""

from __future__ import annotations

import argparse
import dataclasses

from mvdesc.checkpoint import MVDescModel, load_model, save_checkpoint

VIEW_TENSORS = ("renderer.rho", "renderer.phi", "renderer.theta")  # one entry per learned viewpoint


def view_subset(model: MVDescModel, views: list[int]) -> MVDescModel:
    """``model`` drawing only the learned viewpoints ``views`` (indices, in that order); the CNN,
    fusion and embedding are the same tensors (soft-view pooling takes any number of views)."""
    n = model.cfg.render.num_views
    if not views or len(set(views)) != len(views) or not all(0 <= v < n for v in views):
        raise SystemExit(f"error: --views must be distinct indices in 0..{n - 1}")
    cfg = dataclasses.replace(model.cfg, render=dataclasses.replace(model.cfg.render, num_views=len(views)))
    state = model.state_dict()
    for k in VIEW_TENSORS:
        state[k] = state[k][views].clone()
    out = MVDescModel(cfg)
    out.load_state_dict(state, strict=True)
    return out.eval()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default=None, help="default: the bundled default")
    ap.add_argument("--views", required=True, help="comma-separated viewpoint indices to keep")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    src = load_model(args.checkpoint)
    views = [int(v) for v in args.views.split(",")]
    digest = save_checkpoint(view_subset(src.model, views), args.out, {
        "source": f"benchmarks.studies.view_subset of {src.model_id}", "views": views,
        "trained_on": f"as {src.model_id} (its viewpoints {views} only; no training)"})
    print(f"mvdesc-{digest[:12]} -> {args.out}")


if __name__ == "__main__":
    main()
