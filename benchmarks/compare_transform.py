"""Compare a registration JSON (``mvdesc register --json``) with a 3DMatch gt.log pair.

usage: python benchmarks/compare_transform.py RESULT.json gt.log I J
(for pair (I, J) the source is fragment J and the target fragment I, so T should equal gt's.)
"""

import json
import sys

import numpy as np

from mvdesc.registration import rotation_error_deg, translation_error
from mvdesc.threedmatch import read_gt_log


def main() -> int:
    result, gt_log, i, j = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    est = np.array(json.load(open(result))["transformation"])
    truth = read_gt_log(gt_log)[(i, j)]
    rot, trans = rotation_error_deg(est, truth), translation_error(est, truth)
    ok = rot < 5.0 and trans < 0.10
    print(f"pair ({i}, {j}): rotation error {rot:.2f} deg, translation error {100 * trans:.1f} cm -> "
          f"{'within' if ok else 'NOT within'} 5 deg / 10 cm")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
