"""Image-level novelty detection on class tokens (paper Sec. III-B).

A faiss flat index holds the class token of every image the head was trained on. A new image's
distance d_new is the (Euclidean) distance to its nearest entry; it is novel when d_new >= tau,
tau = mu + alpha * sigma over the index's own nearest-other-entry distances. With fewer than two
entries tau is +inf and every image is novel (the first image always asks for a label).

metric "l2": IndexFlatL2 (faiss returns squared L2; distances here are its square root).
metric "cosine": vectors normalised to unit length in an IndexFlatIP; distance = 1 - cos.
"""
from __future__ import annotations

import math

import faiss
import numpy as np

from ..errors import UserError

METRICS = ("l2", "cosine")


class NoveltyIndex:
    def __init__(self, metric: str = "l2", dim: int = 384):
        if metric not in METRICS:
            raise UserError(f"unknown novelty metric {metric!r} (known: {', '.join(METRICS)})")
        self.metric = metric
        self.dim = int(dim)
        self.index = faiss.IndexFlatL2(self.dim) if metric == "l2" else faiss.IndexFlatIP(self.dim)
        self._nn: np.ndarray = np.zeros(0, dtype=np.float64)   # nearest-other-entry distances
        self._dirty = False

    def __len__(self) -> int:
        return int(self.index.ntotal)

    def __getstate__(self) -> dict:
        """Picklable (a resume snapshot): the faiss index as its vectors, which a flat index adds
        back bit for bit."""
        state = dict(self.__dict__)
        state["index"] = self.vectors().copy()
        return state

    def __setstate__(self, state: dict) -> None:
        vectors = state.pop("index")
        self.__dict__.update(state)
        self.index = faiss.IndexFlatL2(self.dim) if self.metric == "l2" else faiss.IndexFlatIP(self.dim)
        if len(vectors):
            self.index.add(np.ascontiguousarray(vectors, dtype=np.float32))

    def _prep(self, tokens) -> np.ndarray:
        x = np.ascontiguousarray(np.asarray(tokens, dtype=np.float32).reshape(-1, self.dim))
        if not np.all(np.isfinite(x)):
            raise ValueError("class tokens must be finite")
        if self.metric == "cosine":
            x = x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)
            x = np.ascontiguousarray(x, dtype=np.float32)
        return x

    def _to_distance(self, raw: np.ndarray) -> np.ndarray:
        raw = raw.astype(np.float64)
        if self.metric == "l2":
            return np.sqrt(np.maximum(raw, 0.0))
        return np.clip(1.0 - raw, 0.0, 2.0)

    def add(self, tokens) -> None:
        x = self._prep(tokens)
        if x.shape[0]:
            self.index.add(x)
            self._dirty = True

    def reset(self) -> None:
        self.index.reset()
        self._nn = np.zeros(0)
        self._dirty = False

    def vectors(self) -> np.ndarray:
        return self.index.reconstruct_n(0, len(self)) if len(self) else np.zeros((0, self.dim), np.float32)

    def nearest_other_distances(self) -> np.ndarray:
        """(N,) distance of each entry to its closest other entry (recomputed after add)."""
        if self._dirty:
            n = len(self)
            if n < 2:
                self._nn = np.zeros(0)
            else:
                raw, ids = self.index.search(self.vectors(), 2)
                own = np.arange(n)[:, None]
                # the entry itself is normally the first hit; pick the best hit that is not itself
                raw = np.where(ids == own, np.nan, raw)
                best = np.where(np.isnan(raw[:, 0]), raw[:, 1], raw[:, 0])
                self._nn = self._to_distance(best)
            self._dirty = False
        return self._nn

    def threshold(self, alpha: float) -> float:
        """tau = mu + alpha * sigma of the nearest-other-entry distances; inf with < 2 entries."""
        nn = self.nearest_other_distances()
        if len(self) < 2:
            return math.inf
        return float(nn.mean() + alpha * nn.std())

    def distance(self, token) -> float:
        """Distance of a token to its nearest entry (inf for an empty index)."""
        return float(self.distances(token)[0])

    def distances(self, tokens) -> np.ndarray:
        x = self._prep(tokens)
        if len(self) == 0:
            return np.full(x.shape[0], np.inf)
        raw, _ = self.index.search(x, 1)
        return self._to_distance(raw[:, 0])

    def is_novel(self, token, alpha: float) -> bool:
        if len(self) < 2:
            return True
        return self.distance(token) >= self.threshold(alpha)

    # persistence
    def state(self) -> dict:
        return {"metric": self.metric, "dim": self.dim, "vectors": self.vectors()}

    def save(self, path) -> None:
        np.savez(path, metric=np.array(self.metric), dim=np.array(self.dim), vectors=self.vectors())

    @classmethod
    def load(cls, path) -> NoveltyIndex:
        with np.load(path, allow_pickle=False) as z:
            idx = cls(str(z["metric"]), int(z["dim"]))
            vec = z["vectors"]
        if vec.shape[0]:
            # vectors are stored already normalised for cosine; normalising again is a no-op
            idx.add(vec)
        return idx


def replay(tokens, alpha: float = 1.0, metric: str = "l2", forced=(), check=None, prior=None,
           second_gap: int = 1) -> list[int]:
    """The novelty trigger over a fixed sequence of class tokens ((N, D), one per camera frame in
    the order the robot saw them): the indices it asks about. Every asked frame's token joins the
    index, as in the HiL loop. forced: indices asked whatever their novelty (an episode's other
    triggers: unfamiliar, reroute, ...); check: (N,) bool, the frames the trigger looks at (None:
    all; a frame not checked is asked only when forced); prior: (M, D) tokens in the index before
    the first frame (a resumed session's images); second_gap: with one image in the index, frames
    less than this many after it are not novel (HilConfig.second_gap). Same rule as
    `NoveltyIndex.is_novel` and the HiL loop's, so
    with an episode's recorded tokens and its non-novel asks as `forced` this gives back the
    episode's asks - on those frames; it does not know where the robot would have driven instead."""
    x = np.asarray(tokens, dtype=np.float32)
    if x.ndim != 2:
        raise ValueError(f"tokens must be (N, D), got shape {x.shape}")
    forced = {int(i) for i in forced}
    idx = NoveltyIndex(metric, x.shape[1])
    if prior is not None and len(prior):
        idx.add(prior)
    asked = []
    first = -10 ** 9                 # the frame whose ask made the index one image
    for i, t in enumerate(x):
        looks = check is None or bool(check[i])
        if looks and len(idx) == 1 and i - first < second_gap:
            looks = False
        if i in forced or (looks and idx.is_novel(t, alpha)):
            idx.add(t)
            asked.append(i)
            if len(idx) == 1:
                first = i
    return asked
