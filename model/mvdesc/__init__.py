"""mvdesc: learned local multi-view descriptors for 3D point clouds (Li et al., CVPR 2020)."""

__version__ = "0.1.0"

# the environment variable naming the checkpoint to use when none is given (mvdesc.checkpoint.resolve_checkpoint)
CHECKPOINT_ENV = "MVDESC_CHECKPOINT"
