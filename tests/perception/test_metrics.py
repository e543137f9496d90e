import numpy as np
import pytest

from chungus_bullet.perception.metrics import average_precision, hdr, hdr_table, novelty_metrics, roc_auc


def test_hdr_by_hand():
    pa = np.array([0.1, 0.5, 0.9, 0.4, 0.2])
    pb = np.array([0.9, 0.55, 0.1, 0.4, 0.45])
    t = np.array([1, 0, -1, 1, 1])
    # d = 0.8, 0.05, -0.8, 0, 0.25 ; delta 0.1 -> 1, 0, -1, 0, 1 -> one disagreement (4th)
    assert hdr(pa, pb, t, 0.1) == pytest.approx(1 / 5)
    # delta 0.5 -> 1, 0, -1, 0, 0 -> 2 disagreements
    assert hdr(pa, pb, t, 0.5) == pytest.approx(2 / 5)
    tab = hdr_table(pa, pb, t)
    assert tab[0.5]["equal"] == 0.0 and tab[0.5]["unequal"] == pytest.approx(2 / 4)
    assert tab["counts"] == {"all": 5, "equal": 1, "unequal": 4}


def _brute_auc(s, y):
    pos, neg = s[y], s[~y]
    return np.mean([(p > n) + 0.5 * (p == n) for p in pos for n in neg])


def test_roc_and_ap_against_brute_force():
    rng = np.random.default_rng(0)
    s = np.round(rng.random(60), 1)            # ties on purpose
    y = rng.random(60) < 0.6
    assert roc_auc(s, y) == pytest.approx(_brute_auc(s, y))
    # average precision: sum over distinct thresholds of (R_k - R_{k-1}) P_k
    thr = np.unique(s)[::-1]
    ap, prev = 0.0, 0.0
    for th in thr:
        pred = s >= th
        tp = (pred & y).sum()
        prec, rec = tp / pred.sum(), tp / y.sum()
        ap += (rec - prev) * prec
        prev = rec
    assert average_precision(s, y) == pytest.approx(ap)


def test_novelty_metrics_perfect_separation():
    s = np.array([0.1, 0.2, 0.3, 1.0, 2.0, 3.0])
    y = np.array([0, 0, 0, 1, 1, 1])
    m = novelty_metrics(s, y, 0.5)
    assert m["accuracy"] == 1.0 and m["f1"] == 1.0 and m["roc_auc"] == 1.0 and m["pr_auc"] == 1.0


def test_accuracy_f1_and_the_small_cases_by_hand():
    from chungus_bullet.perception.metrics import accuracy_f1
    # scores >= 0.5 are called novel: predicted T T F F, truth T F T F -> tp 1, fp 1, fn 1
    acc, f1 = accuracy_f1([0.9, 0.5, 0.4, 0.1], [True, False, True, False], 0.5)
    assert acc == 0.5 and f1 == pytest.approx(2 / 4)
    assert accuracy_f1([0.1, 0.2], [False, False], 0.5) == (1.0, 0.0)      # nothing novel, nothing called
    # one positive, ranked first: AP 1 and AUC 1; ranked last: AP = its precision 1/3, AUC 0
    assert average_precision([0.9, 0.2, 0.1], [1, 0, 0]) == 1.0 and roc_auc([0.9, 0.2, 0.1], [1, 0, 0]) == 1.0
    assert average_precision([0.1, 0.2, 0.9], [1, 0, 0]) == pytest.approx(1 / 3)
    assert roc_auc([0.1, 0.2, 0.9], [1, 0, 0]) == 0.0
    assert roc_auc([0.5, 0.5], [1, 0]) == 0.5                               # a tie counts one half
    assert np.isnan(roc_auc([0.1, 0.2], [1, 1])) and np.isnan(average_precision([0.1], [0]))
    assert np.isnan(hdr([], [], [], 0.1))
