"""The grid limits of :mod:`mvdesc.ops.sampling`, in a module of their own so that the numpy
definitions and the compiled kernels (:mod:`mvdesc.ops.sampling_kernels`) share them without
importing each other."""

MAX_KEY = 2.0 ** 62  # packed keys stay below this (int64 with room to spare)
MAX_CELL = 2.0 ** 53  # |floor(p / voxel)| beyond this is not an exact integer in float64
