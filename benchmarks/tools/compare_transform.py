"""Compare a registration JSON (``mvdesc register --json``) with a 3DMatch gt.log pair.

usage: python -m benchmarks.tools.compare_transform RESULT.json gt.log I J
(for pair (I, J) the source is fragment J and the target fragment I, so T should equal gt's.)
Exits 0 when the pose is within 5 degrees and 10 cm of the truth, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mvdesc.registration import rotation_error_deg, translation_error
from mvdesc.threedmatch import read_gt_log


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("result", help="the JSON of `mvdesc register --json`")
    ap.add_argument("gt_log", help="3DMatch gt.log")
    ap.add_argument("i", type=int, help="target fragment of the pair")
    ap.add_argument("j", type=int, help="source fragment of the pair")
    args = ap.parse_args()
    result, gt_log, i, j = args.result, args.gt_log, args.i, args.j
    est = np.array(json.load(open(result))["transformation"])
    truth = read_gt_log(gt_log)[(i, j)]
    rot, trans = rotation_error_deg(est, truth), translation_error(est, truth)
    ok = rot < 5.0 and trans < 0.10
    print(f"pair ({i}, {j}): rotation error {rot:.2f} deg, translation error {100 * trans:.1f} cm -> "
          f"{'within' if ok else 'NOT within'} 5 deg / 10 cm")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
