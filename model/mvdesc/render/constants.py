"""The renderer's numeric conventions (:mod:`mvdesc.render.cameras` explains each), in a module
of their own so that the torch-free inference path shares them."""

W_EPS = 1e-5  # points with |clip_w| below this are skipped
RADIUS_EPS = 1e-5  # points with a world disc radius below this are skipped
PARALLEL_SIN = 1e-3  # |unit up x unit direction| below this (about 0.06 degrees): parallel
UP_TILT = 1e-2  # radians: how far up is tilted for a direction parallel to it
