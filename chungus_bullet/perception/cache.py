"""FeatureCache: what a HiL session or a training run keeps of its labels - per labelled image its
id and class token, per labelled pixel its 384-D feature, the pair labels - and its .npz file.

    cache = FeatureCache(); cache.add_image(id, token); cache.add_label(label, f_a, f_b)
    X, ia, ib, t = cache.training_arrays(); cache.save(path); FeatureCache.load(path)
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..labels import PairLabel
from .base import FEATURE_DIM


class FeatureCache:
    """Per labelled image: its id and class token; per labelled pixel: its 384-D feature
    (deduplicated by (image, x, y)); the pair labels as PairLabel."""

    def __init__(self, dim: int = FEATURE_DIM):
        self.dim = dim
        self.image_ids: list[str] = []
        self._tokens: list[np.ndarray] = []
        self._image_index: dict[str, int] = {}
        self._pixel_index: dict[tuple[str, int, int], int] = {}
        self._features: list[np.ndarray] = []
        self.labels: list[PairLabel] = []
        self._pairs: list[tuple[int, int]] = []

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def n_images(self) -> int:
        return len(self.image_ids)

    def has_image(self, image_id: str) -> bool:
        return image_id in self._image_index

    def add_image(self, image_id: str, class_token) -> None:
        if image_id in self._image_index:
            return
        tok = np.asarray(class_token, dtype=np.float32).reshape(-1)
        if tok.shape[0] != self.dim:
            raise ValueError(f"class token must have {self.dim} values, got {tok.shape[0]}")
        self._image_index[image_id] = len(self.image_ids)
        self.image_ids.append(image_id)
        self._tokens.append(tok)

    def _pixel(self, image_id: str, x: int, y: int, feat) -> int:
        key = (image_id, int(x), int(y))
        row = self._pixel_index.get(key)
        if row is None:
            f = np.asarray(feat, dtype=np.float32).reshape(-1)
            if f.shape[0] != self.dim:
                raise ValueError(f"pixel feature must have {self.dim} values, got {f.shape[0]}")
            row = len(self._features)
            self._pixel_index[key] = row
            self._features.append(f)
        return row

    def add_label(self, label: PairLabel, feat_a, feat_b) -> None:
        for img in (label.image_a, label.image_b):
            if img not in self._image_index:
                raise ValueError(f"image {img!r} not in the cache: add_image first")
        ra = self._pixel(label.image_a, label.xa, label.ya, feat_a)
        rb = self._pixel(label.image_b, label.xb, label.yb, feat_b)
        self.labels.append(label)
        self._pairs.append((ra, rb))

    def class_tokens(self) -> np.ndarray:
        return np.stack(self._tokens) if self._tokens else np.zeros((0, self.dim), np.float32)

    def class_token(self, image_id: str) -> np.ndarray:
        return self._tokens[self._image_index[image_id]]

    def pixel_features(self) -> np.ndarray:
        return np.stack(self._features) if self._features else np.zeros((0, self.dim), np.float32)

    def training_arrays(self):
        """(X (P, 384) float32, ia (L,), ib (L,), t (L,))."""
        pairs = np.asarray(self._pairs, dtype=np.int64).reshape(-1, 2)
        t = np.asarray([l.t for l in self.labels], dtype=np.float32)
        return self.pixel_features(), pairs[:, 0], pairs[:, 1], t

    # persistence (npz, no pickle)
    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pix_keys = sorted(self._pixel_index.items(), key=lambda kv: kv[1])
        pix_img = np.array([self._image_index[k[0]] for k, _ in pix_keys], dtype=np.int64)
        pix_xy = np.array([[k[1], k[2]] for k, _ in pix_keys], dtype=np.int64).reshape(-1, 2)
        lab = np.array([[self._image_index[l.image_a], l.xa, l.ya, self._image_index[l.image_b], l.xb, l.yb, l.t]
                        for l in self.labels], dtype=np.int64).reshape(-1, 7)
        buf = io.BytesIO()
        np.savez(buf, dim=np.array(self.dim), image_ids=np.array(self.image_ids, dtype=np.str_),
                 tokens=self.class_tokens(), pixel_image=pix_img, pixel_xy=pix_xy,
                 features=self.pixel_features(), labels=lab, pairs=np.asarray(self._pairs, np.int64).reshape(-1, 2))
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> FeatureCache:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: no such feature cache")
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise UserError(f"{path}: not a feature cache ({type(exc).__name__})") from None
        with z:
            cache = cls(int(z["dim"]))
            ids = [str(s) for s in z["image_ids"]]
            for i, tok in zip(ids, z["tokens"]):
                cache.add_image(i, tok)
            feats = z["features"]
            for (img, (x, y)), f in zip(zip(z["pixel_image"], z["pixel_xy"]), feats):
                cache._pixel(ids[int(img)], int(x), int(y), f)
            for row, (ra, rb) in zip(z["labels"], z["pairs"]):
                ia_, xa, ya, ib_, xb, yb, t = (int(v) for v in row)
                cache.labels.append(PairLabel(ids[ia_], xa, ya, ids[ib_], xb, yb, t))
                cache._pairs.append((int(ra), int(rb)))
        return cache
