"""The renderer's numeric conventions (:mod:`mvdesc.render.cameras` explains each) and the culled
renderer's tuning (:mod:`mvdesc.render.culling` explains it), in a module of their own so that
the torch-free inference path and the compiled kernels (:mod:`mvdesc.render.compiled`) share
them without importing the modules that call those kernels."""

W_EPS = 1e-5  # points with |clip_w| below this are skipped
RADIUS_EPS = 1e-5  # points with a world disc radius below this are skipped
PARALLEL_SIN = 1e-3  # |unit up x unit direction| below this (about 0.06 degrees): parallel
UP_TILT = 1e-2  # radians: how far up is tilted for a direction parallel to it

# Safety margins of the culled renderer's conservative cell tests (the point tests run in float32).
PLANE_MARGIN = 1e-4  # relative to the magnitude of the clip coordinate
Z_MARGIN = 1e-5  # NDC z
SCREEN_MARGIN = 1e-4  # NDC x, y
TILE = 8  # pixels per side of the coarse z-maximum tiles
SPAN_MARGIN = 1e-3  # pixels: disc_span's margin, far above float32 rounding of the coverage test
CHUNK = 256  # points projected at a time (bounded buffers whatever a cell holds)
SMALL_DISC = 2.0  # pixels: discs up to this screen radius test their span; larger ones their rows' chords
QUAD_DISC = 0.99  # pixels: discs under this screen radius test the 2 x 2 pixels around their centre
