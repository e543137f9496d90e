"""The navigation scale of a trained head: calibration, familiarity and the collapse check.

Arrays in, arrays out; TraversabilityModel.retrain fits these on its labelled pixels, and the map
fuses the calibrated value with unfamiliar pixels capped (docs/ARCHITECTURE.md, "Design choices
worth knowing"). None of it is in the paper: the ranking loss (Sec. III-B) fixes only the order
of the head's outputs, and the map needs a scale.

    cal = fit_calibration(p, ia, ib, t)        # p: the head's outputs on the labelled pixels
    trav = calibrate(raw, cal, labels_alike)   # [0, 1], monotone: every HDR unchanged
    ref = fit_familiarity(errors)              # errors: reconstruction MSE on the labelled pixels
    nav = cap_unfamiliar(trav, familiarity(novelty, ref))
"""
from __future__ import annotations

import numpy as np

NEUTRAL_TRAVERSABILITY = 0.5     # calibrated value when the labels carry no scale (all "equal")
CALIBRATION_PERCENTILES = (5.0, 95.0)   # fallback while the head does not separate the sides
CALIBRATION_MIN_SPREAD = 0.05    # below this the two sides' medians (then the percentiles) are "alike"

# Familiarity: the head ranks only what resembles its labelled pixels; on a thing it has never
# been asked about (a parking block in the first minute at night) its output is an
# extrapolation. The reconstruction error says which pixels those are: below FAMILIAR_LO x the
# FAMILIAR_PERCENTILE-th percentile of the labelled pixels' error a pixel is familiar, above
# FAMILIAR_HI x it unfamiliar, linear between; an unfamiliar pixel may still say "obstacle", but
# it cannot vouch for more than UNFAMILIAR_CAP (risky ground the controller avoids when it can;
# the smart selection labels the highest-error pixels next).
FAMILIAR_PERCENTILE = 95.0
FAMILIAR_LO, FAMILIAR_HI = 2.5, 5.0
UNFAMILIAR_CAP = 0.4

# A fit that saturated (every output ~0 or ~1: dead units, no gradient left): healthy HiL fits end
# at a loss of 0.01-0.03 with a 5-95 % spread of 0.7-0.9 on the labelled pixels.
COLLAPSE_SPREAD = 0.05           # spread of the outputs on the labelled pixels below this ...
COLLAPSE_LOSS = 0.1              # ... with the loss still above this, and unequal pairs to separate


def fit_calibration(p: np.ndarray, ia, ib, t) -> tuple[float, float] | None:
    """(lo, hi) that map the head's outputs onto [0, 1]: the median output over the pixels that
    were the more traversable side of an unequal pair -> 1, over the less traversable sides -> 0
    (a monotone map: the ranking, and every HDR, is unchanged). Percentiles of all labelled
    outputs (5th -> 0, 95th -> 1) alone were fragile: at night after 7 images, mostly asphalt =
    asphalt, the asphalt cluster sat near the 5th percentile and the whole map fused ~0; they are
    only the fallback while the sides' medians are alike. None: no unequal pair, or every output
    alike (the labels fix no scale).

    p: (N,) the head's outputs on the N labelled pixels; ia, ib: each pair's pixel indices into p;
    t: the pair's target (> 0: b is the more traversable, < 0: a is, 0: equal)."""
    p = np.asarray(p).reshape(-1)
    if p.shape[0] < 2:
        return None
    ia, ib, t = (np.asarray(a).reshape(-1) for a in (ia, ib, t))
    up, dn = t > 0, t < 0
    if not (up.any() or dn.any()):
        return None                             # only "equal" answers
    better = np.concatenate([ib[up], ia[dn]])
    worse = np.concatenate([ia[up], ib[dn]])
    lo, hi = float(np.median(p[worse])), float(np.median(p[better]))
    if hi - lo < CALIBRATION_MIN_SPREAD:        # the head does not (yet) separate them
        lo, hi = (float(v) for v in np.percentile(p, CALIBRATION_PERCENTILES))
    if hi - lo < CALIBRATION_MIN_SPREAD:        # everything scored alike: nothing to stretch
        return None
    return lo, hi


def calibrate(trav: np.ndarray, calibration: tuple[float, float] | None, labels_alike: bool = False) -> np.ndarray:
    """Head output -> calibrated traversability in [0, 1] (float32). Without a calibration: the
    output itself, or NEUTRAL_TRAVERSABILITY everywhere when the head was trained but every label
    says "equal" (two asphalt pixels at night: the ranking has no scale, and a whole map at the
    raw 0.1 froze the robot, which then saw nothing new to ask about)."""
    trav = np.asarray(trav, dtype=np.float32)
    if calibration is None:
        if labels_alike:
            return np.full(trav.shape, NEUTRAL_TRAVERSABILITY, dtype=np.float32)
        return trav
    lo, hi = calibration
    return np.clip((trav - lo) * (1.0 / (hi - lo)), 0.0, 1.0).astype(np.float32)


def fit_familiarity(errors: np.ndarray) -> float | None:
    """The reference error: the FAMILIAR_PERCENTILE-th percentile of the labelled pixels'
    reconstruction error (None for fewer than 2 pixels)."""
    errors = np.asarray(errors).reshape(-1)
    if errors.shape[0] < 2:
        return None
    return max(float(np.percentile(errors, FAMILIAR_PERCENTILE)), 1e-12)


def familiarity(novelty: np.ndarray, reference: float | None) -> np.ndarray | None:
    """Per-pixel familiarity in [0, 1] (float32) from a novelty (reconstruction error) map; None
    without a reference (an untrained head)."""
    if reference is None:
        return None
    lo, hi = FAMILIAR_LO * reference, FAMILIAR_HI * reference
    return np.clip((hi - np.asarray(novelty, np.float32)) * (1.0 / (hi - lo)), 0.0, 1.0).astype(np.float32)


def cap_unfamiliar(trav: np.ndarray, conf: np.ndarray | None) -> np.ndarray:
    """What the map fuses: the calibrated traversability with unfamiliar pixels capped. Above the
    cap a value is pulled toward it by (1 - familiarity); below, cap + (trav - cap) conf >= trav."""
    if conf is None:
        return trav
    cap = np.float32(UNFAMILIAR_CAP)
    return np.minimum(trav, cap + (trav - cap) * conf).astype(np.float32)


def collapsed(p: np.ndarray, t, loss_last: float) -> bool:
    """A fit that failed: there are unequal pairs, the loss stayed above COLLAPSE_LOSS and the head
    gives every labelled pixel about the same output (p: its outputs on them)."""
    t = np.asarray(t).reshape(-1)
    if not (t != 0).any() or not loss_last > COLLAPSE_LOSS:
        return False
    lo, hi = np.percentile(np.asarray(p).reshape(-1), [5.0, 95.0])
    return bool(hi - lo < COLLAPSE_SPREAD)
