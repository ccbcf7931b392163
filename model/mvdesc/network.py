"""The MVDesc network (doc section 4): renderer -> in-plane rotations -> CNN -> fusion -> embedding.

Shapes: ``B`` keypoints, ``V`` rendered views, ``R`` in-plane rotations, ``S`` image size,
``C`` CNN channels (the last of ``net.widths``, 128 as published), ``H = W = S/8`` CNN output size, ``D`` descriptor dimension.
This module holds inference-time code only; losses and training live elsewhere.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import CNN_WIDTHS, ModelConfig
from .render.renderer import MultiViewRenderer

CNN_CHANNELS = CNN_WIDTHS[-1]
CNN_STRIDES = (2, 1, 2, 1, 2, 1)


class ConvNormReLU(nn.Module):
    """Conv2d 3x3 (bias) -> InstanceNorm2d (no affine) -> ReLU."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, kernel_size=3, stride=stride, padding=1, bias=True)
        self.norm = nn.InstanceNorm2d(cout, affine=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.norm(self.conv(x)))


class L2NetCNN(nn.Module):
    """L2-Net-like CNN of six layers with ``widths`` output channels (strides 2, 1, 2, 1, 2, 1).
    (n, 1, S, S) depth images -> (n, widths[-1], S/8, S/8)."""

    def __init__(self, widths: tuple[int, ...] = CNN_WIDTHS):
        super().__init__()
        if len(widths) != len(CNN_STRIDES):
            raise ValueError(f"widths must have {len(CNN_STRIDES)} entries, got {widths!r}")
        self.layers = tuple(zip((1,) + tuple(widths[:-1]), widths, CNN_STRIDES))
        for i, (cin, cout, stride) in enumerate(self.layers, start=1):
            self.add_module(f"layer{i}", ConvNormReLU(cin, cout, stride))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i in range(1, len(self.layers) + 1):
            x = getattr(self, f"layer{i}")(x)
        return x


class SoftViewPool(nn.Module):
    """Soft-view pooling: per-view attention ``a = ConvT(ReLU(Conv(F)))``, softmax over the
    views at every (channel, row, column), fused = sum_v softmax(a)_v * F_v.
    (B, V, C, H, W) -> (B, C, H, W)."""

    def __init__(self, channels: int = CNN_CHANNELS):
        super().__init__()
        half = channels // 2
        self.attn = nn.Sequential(
            nn.Conv2d(channels, half, kernel_size=3, stride=2, padding=1, bias=True),
            nn.ReLU(),
            nn.ConvTranspose2d(half, channels, kernel_size=3, stride=2, padding=1, output_padding=1, bias=True),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, v, c, h, w = x.shape
        a = self.attn(x.reshape(b * v, c, h, w)).reshape(b, v, c, h, w)
        return (torch.softmax(a, dim=1) * x).sum(dim=1)


class MaxViewPool(nn.Module):
    """Element-wise max over the views (MVCNN). (B, V, C, H, W) -> (B, C, H, W)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.max(dim=1).values


class MeanViewPool(nn.Module):
    """Element-wise mean over the views. (B, V, C, H, W) -> (B, C, H, W)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.mean(dim=1)


class FuseptionFusion(nn.Module):
    """Fuseption-ResNet-style fusion (Zhou et al., ECCV 2018): the views are stacked along
    the channels and mixed by parallel 1x1, 3x3 and 1x3->3x1 convolutions, concatenated,
    projected back to ``C`` channels by a 1x1 convolution and added to a 1x1 shortcut.
    (B, V, C, H, W) -> (B, C, H, W)."""

    def __init__(self, views: int, channels: int = CNN_CHANNELS):
        super().__init__()
        cin = views * channels
        half = channels // 2
        self.shortcut = nn.Conv2d(cin, channels, kernel_size=1)
        self.branch1 = nn.Conv2d(cin, half, kernel_size=1)
        self.branch3 = nn.Conv2d(cin, half, kernel_size=3, padding=1)
        self.branch13 = nn.Sequential(
            nn.Conv2d(cin, half, kernel_size=(1, 3), padding=(0, 1)),
            nn.ReLU(),
            nn.Conv2d(half, half, kernel_size=(3, 1), padding=(1, 0)),
        )
        self.mix = nn.Conv2d(3 * half, channels, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, v, c, h, w = x.shape
        x = x.reshape(b, v * c, h, w)
        branches = torch.cat((self.branch1(x), self.branch3(x), self.branch13(x)), dim=1)
        return F.relu(self.shortcut(x) + self.mix(F.relu(branches)))


class NetVLADFusion(nn.Module):
    """NetVLAD over the views (Arandjelovic et al., CVPR 2016), at every feature-map position:
    the ``V`` view features are soft-assigned to ``K`` clusters, their residuals to the
    centroids summed, intra-normalised and L2-normalised, then a 1x1 convolution maps the
    ``K*C`` result back to ``C`` channels. (B, V, C, H, W) -> (B, C, H, W)."""

    def __init__(self, clusters: int = 8, channels: int = CNN_CHANNELS):
        super().__init__()
        self.assign = nn.Conv2d(channels, clusters, kernel_size=1)
        self.centroids = nn.Parameter(torch.randn(clusters, channels) * 0.1)
        self.project = nn.Conv2d(clusters * channels, channels, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, v, c, h, w = x.shape
        k = self.centroids.shape[0]
        a = torch.softmax(self.assign(x.reshape(b * v, c, h, w)).reshape(b, v, k, h, w), dim=2)
        # sum_v a_vk (x_v - c_k) = sum_v a_vk x_v - (sum_v a_vk) c_k
        vlad = torch.einsum("bvkhw,bvchw->bkchw", a, x) - a.sum(dim=1)[:, :, None] * self.centroids[None, :, :, None, None]
        vlad = F.normalize(vlad, dim=2).reshape(b, k * c, h, w)
        vlad = F.normalize(vlad, dim=1)
        return self.project(vlad)


def make_fusion(name: str, views: int, clusters: int, channels: int = CNN_CHANNELS) -> nn.Module:
    """The view fusion ``name`` over ``views`` views of ``channels`` CNN channels."""
    if name == "soft":
        return SoftViewPool(channels)
    if name == "max":
        return MaxViewPool()
    if name == "mean":
        return MeanViewPool()
    if name == "fuseption":
        return FuseptionFusion(views, channels)
    if name == "netvlad":
        return NetVLADFusion(clusters, channels)
    raise ValueError(f"unknown fusion {name!r}")


def rot90_images(x: torch.Tensor, k: int) -> torch.Tensor:
    """``torch.rot90(x, k, dims=(-2, -1))`` written as flips and transposes, which every export
    format has (ONNX has no rot90); the same values, bit for bit."""
    k %= 4
    if k == 0:
        return x
    if k == 1:
        return x.transpose(-2, -1).flip(-2)
    if k == 2:
        return x.flip(-2).flip(-1)
    return x.transpose(-2, -1).flip(-1)


def augment_rotations(images: torch.Tensor, num_rotations: int) -> torch.Tensor:
    """(B, V, S, S) -> (B, V*R, 1, S, S): ``[x, rot90(x, 1), rot90(x, 2), rot90(x, 3)]`` for
    R = 4 (``[x, rot90(x, 2)]`` for R = 2), concatenated on the view axis: view ``r*V + k``."""
    x = images.unsqueeze(2)
    step = 4 // num_rotations
    return torch.cat([rot90_images(x, r * step) for r in range(num_rotations)], dim=1)


class MVDescModel(nn.Module):
    """Renderer + network. Submodules ``renderer``, ``cnn``, ``fusion``, ``embed``."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        s = cfg.render.image_size
        if s % 8:
            raise ValueError("image_size must be a multiple of 8 (three stride-2 layers)")
        self.renderer = MultiViewRenderer(cfg.render)
        channels = cfg.net.widths[-1]
        self.cnn = L2NetCNN(cfg.net.widths)
        self.fusion = make_fusion(cfg.net.fusion, cfg.total_views, cfg.net.netvlad_clusters, channels)
        self.embed = nn.Sequential(nn.Conv2d(channels, cfg.net.desc_dim, kernel_size=s // 8))

    @property
    def desc_dim(self) -> int:
        return self.cfg.net.desc_dim

    def render(
        self, points: torch.Tensor, radii: torch.Tensor, centers: torch.Tensor, normals: torch.Tensor,
        dist_factor: float | None = None, backend: str = "auto", index=None, ups: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Depth images (B, V, S, S); see :meth:`MultiViewRenderer.forward`."""
        df = self.cfg.dist_factor if dist_factor is None else dist_factor
        return self.renderer(points, radii, centers, normals, dist_factor=df, backend=backend, index=index, ups=ups)

    def embed_views(self, images: torch.Tensor) -> torch.Tensor:
        """(B, V, S, S) depth images -> (B, D) unit descriptors (in the CNN's dtype)."""
        x = augment_rotations(images, self.cfg.net.num_rotations)
        b, v, _, s, _ = x.shape
        feats = self.cnn(x.reshape(b * v, 1, s, s))
        feats = feats.reshape(b, v, *feats.shape[1:])
        fused = self.fusion(feats)
        return F.normalize(self.embed(fused).flatten(1), p=2, dim=1)

    def forward(
        self, points: torch.Tensor, radii: torch.Tensor, centers: torch.Tensor, normals: torch.Tensor,
        dist_factor: float | None = None,
    ) -> torch.Tensor:
        """(B, D) descriptors of keypoints ``centers`` (B, 3) with ``normals`` (B, 3) in the
        cloud ``points`` (N, 3) with world point radii ``radii`` (N,)."""
        return self.embed_views(self.render(points, radii, centers, normals, dist_factor))
