"""mvdesc: learned local multi-view descriptors for 3D point clouds (Li et al., CVPR 2020)."""

__version__ = "0.1.0"
