"""Many scans in one frame (``mvdesc reconstruct``): describe each fragment once, register the
candidate pairs on an executor, optimise a pose graph, write the poses, edges, a merged cloud
and a picture.

:func:`reconstruct` and :class:`ReconstructOptions` / :class:`ReconstructResult` (:mod:`.job`);
the inputs and their checks (:mod:`.inputs`), the on-disk cache and pair records
(:mod:`.store`), the worker tasks (:mod:`.tasks`), candidate pairs (:mod:`.pairs`), the pose
graph (:mod:`.posegraph`) and the files written (:mod:`.outputs`).
"""

from .job import GRAPH_DISTANCE_FACTOR, Interrupted, ReconstructOptions, ReconstructResult, fragment_seed, reconstruct
from .outputs import read_trajectory

__all__ = ["GRAPH_DISTANCE_FACTOR", "Interrupted", "ReconstructOptions", "ReconstructResult", "fragment_seed", "read_trajectory", "reconstruct"]
