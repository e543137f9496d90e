"""Two scripted annotators of your own, for automated tests of a labelling setup.

    chungus-bullet run --annotator examples.annotators:UnsureIsEqual      # from the repository root
    chungus-bullet run --annotator examples.annotators:ObstaclesOnly

An annotator implements `annotate(request)`: the request carries both images and pixels
(`rgb_a`, `xa`, `ya`, `rgb_b`, `xb`, `yb`), their depth (`depth_a`, `depth_b`), the network's
current prediction (`pred_a`, `pred_b`) and guess (`predicted_t`), why the robot asked
(`reason`), and in simulation the ground truth (`gt_a`, `gt_b`). It answers -1 (pixel a is more
traversable), 0 (equal), 1 (pixel b is), SKIP (no label for this pair) or None (stop the session;
every label so far is kept). Subclassing ScriptedAnnotator charges the paper's 1.5 s per label.
"""
from __future__ import annotations

import numpy as np

from chungus_bullet.hil.annotators import SKIP, PairRequest, ScriptedAnnotator
from chungus_bullet.labels import relation_from_values


class UnsureIsEqual(ScriptedAnnotator):
    """A person who answers "equal" when the two pixels are close in traversability (within
    `unsure`, a wider margin than the oracle's 0.1), and otherwise gets it wrong with probability
    `noise` (seeded per pair)."""

    def __init__(self, seed: int = 0, unsure: float = 0.3, noise: float = 0.1):
        self.seed, self.unsure, self.noise = seed, unsure, noise

    def annotate(self, request: PairRequest):
        if request.gt_a is None or request.gt_b is None:
            return SKIP                                          # nothing to go by: can't tell
        t = relation_from_values(request.gt_a, request.gt_b, self.unsure)
        rng = np.random.default_rng([self.seed, request.index, request.xa, request.ya, request.xb, request.yb])
        if t != 0 and rng.random() < self.noise:
            t = -t
        return t


class ObstaclesOnly(ScriptedAnnotator):
    """Labels only the pairs in which one pixel is an obstacle (ground truth below `below`); every
    other pair is skipped."""

    def __init__(self, below: float = 0.2):
        self.below = below

    def annotate(self, request: PairRequest):
        a, b = request.gt_a, request.gt_b
        if a is None or b is None or min(a, b) >= self.below or max(a, b) < self.below:
            return SKIP
        return relation_from_values(a, b, 0.1)
