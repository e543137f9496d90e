"""Evaluation metrics (paper Sec. IV).

HDR_delta (Human Disagreement Rate): d = p_b - p_a; predicted relation +1 if d > delta, -1 if
d < -delta, else 0; a disagreement when it differs from the label t; HDR = disagreements / pairs,
pooled over the whole set (also reported for equal-only and unequal-only pairs).

Novelty detection: scores = nearest-neighbour distances, positive class = novel (an image from
another environment). Accuracy and F1 at a threshold (novel when score >= tau); ROC-AUC (Mann-
Whitney, ties count one half) and PR-AUC (average precision, the step-wise area of the
precision-recall curve, as scikit-learn's average_precision_score).
"""
from __future__ import annotations

import numpy as np

HDR_DELTAS = (0.1, 0.25, 0.5)


def predicted_relation(pa, pb, delta: float) -> np.ndarray:
    d = np.asarray(pb, dtype=np.float64) - np.asarray(pa, dtype=np.float64)
    return np.where(d > delta, 1, np.where(d < -delta, -1, 0))


def hdr(pa, pb, t, delta: float) -> float:
    """Fraction of pairs whose predicted relation differs from the label; nan for no pairs."""
    t = np.asarray(t).astype(int)
    if t.size == 0:
        return float("nan")
    return float(np.mean(predicted_relation(pa, pb, delta) != t))


def hdr_table(pa, pb, t, deltas=HDR_DELTAS) -> dict:
    """{delta: {"all": .., "equal": .., "unequal": ..}} and pair counts."""
    pa, pb, t = np.asarray(pa), np.asarray(pb), np.asarray(t).astype(int)
    eq = t == 0
    out = {}
    for d in deltas:
        out[d] = {"all": hdr(pa, pb, t, d), "equal": hdr(pa[eq], pb[eq], t[eq], d),
                  "unequal": hdr(pa[~eq], pb[~eq], t[~eq], d)}
    out["counts"] = {"all": int(t.size), "equal": int(eq.sum()), "unequal": int((~eq).sum())}
    return out


def accuracy_f1(scores, labels, threshold: float) -> tuple[float, float]:
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels).astype(bool)
    pred = s >= threshold
    acc = float(np.mean(pred == y)) if y.size else float("nan")
    tp = float(np.sum(pred & y))
    fp = float(np.sum(pred & ~y))
    fn = float(np.sum(~pred & y))
    f1 = 2 * tp / (2 * tp + fp + fn) if (2 * tp + fp + fn) > 0 else 0.0
    return acc, f1


def roc_auc(scores, labels) -> float:
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels).astype(bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    # average ranks (ties get the mean rank)
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(s.size, dtype=np.float64)
    sorted_s = s[order]
    i = 0
    while i < s.size:
        j = i
        while j + 1 < s.size and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i:j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def average_precision(scores, labels) -> float:
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels).astype(bool)
    n_pos = int(y.sum())
    if n_pos == 0:
        return float("nan")
    order = np.argsort(-s, kind="mergesort")
    s_sorted, y_sorted = s[order], y[order]
    # thresholds at distinct score values
    distinct = np.where(np.diff(s_sorted))[0]
    idx = np.r_[distinct, s.size - 1]
    tps = np.cumsum(y_sorted)[idx]
    fps = (idx + 1) - tps
    precision = tps / (tps + fps)
    recall = tps / n_pos
    recall_prev = np.r_[0.0, recall[:-1]]
    return float(np.sum((recall - recall_prev) * precision))


def novelty_metrics(scores, labels, threshold: float) -> dict:
    acc, f1 = accuracy_f1(scores, labels, threshold)
    return {"accuracy": acc, "f1": f1, "roc_auc": roc_auc(scores, labels),
            "pr_auc": average_precision(scores, labels), "threshold": float(threshold)}
