"""CLEAR MOT tracking metrics (Bernardin and Stiefelhagen 2008) on floor positions.

Pure functions over per-frame ``{id: (x, y)}`` mappings, so the tracker benchmark, the tests
and offline evaluations of recordings all count misses, false positives and identity
switches the same way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

Positions = Mapping[int, tuple[float, float]]


@dataclass(frozen=True, slots=True)
class MotResult:
    """Totals over a sequence; ``mota = 1 - (fn + fp + idsw) / gt``."""

    frames: int
    gt: int
    matches: int
    fn: int
    fp: int
    idsw: int
    mota: float
    motp_m: float
    """Mean distance of the matched pairs."""
    rmse_m: float
    """Root mean square distance of the matched pairs."""


def clear_mot(
    gt_frames: Sequence[Positions], track_frames: Sequence[Positions], threshold: float = 0.3
) -> MotResult:
    """Match hypotheses to ground truth frame by frame within ``threshold`` metres.

    As in CLEAR MOT, a correspondence from the previous frame is kept while it stays within
    the threshold (so a nearer newcomer does not cause a switch); the rest are matched by
    the Hungarian method on distance. An identity switch is a ground-truth object matched
    to a different hypothesis than at its last match.
    """
    if len(gt_frames) != len(track_frames):
        raise ValueError(f"{len(gt_frames)} ground-truth frames but {len(track_frames)} tracked")
    previous: dict[int, int] = {}  # gt id -> hypothesis id, last frame
    last_match: dict[int, int] = {}  # gt id -> hypothesis id, last time it was matched
    gt_total = fn = fp = idsw = matches = 0
    dist_sum = sq_sum = 0.0
    for gt, hyp in zip(gt_frames, track_frames, strict=True):
        gt_total += len(gt)
        current: dict[int, int] = {}
        for g, h in previous.items():
            if g in gt and h in hyp and math.dist(gt[g], hyp[h]) < threshold:
                current[g] = h
        free_g = [g for g in gt if g not in current]
        used = set(current.values())
        free_h = [h for h in hyp if h not in used]
        if free_g and free_h:
            a = np.array([gt[g] for g in free_g], dtype=np.float64)
            b = np.array([hyp[h] for h in free_h], dtype=np.float64)
            d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
            rows, cols = linear_sum_assignment(np.where(d < threshold, d, 1e9))
            for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
                if d[r, c] < threshold:
                    g, h = free_g[r], free_h[c]
                    current[g] = h
                    if g in last_match and last_match[g] != h:
                        idsw += 1
        for g, h in current.items():
            dist = math.dist(gt[g], hyp[h])
            dist_sum += dist
            sq_sum += dist * dist
            last_match[g] = h
        matches += len(current)
        fn += len(gt) - len(current)
        fp += len(hyp) - len(current)
        previous = current
    mota = 1.0 - (fn + fp + idsw) / gt_total if gt_total else 1.0
    return MotResult(
        frames=len(gt_frames),
        gt=gt_total,
        matches=matches,
        fn=fn,
        fp=fp,
        idsw=idsw,
        mota=mota,
        motp_m=dist_sum / matches if matches else 0.0,
        rmse_m=math.sqrt(sq_sum / matches) if matches else 0.0,
    )
