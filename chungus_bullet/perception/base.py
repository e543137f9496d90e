"""What every backbone is and returns (perception/backbone.py: the embedded ones and the registry;
perception/dinov2.py: DINOv2): an RGB image -> a coarse 384-D feature grid + a 384-D class token."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..errors import UserError

FEATURE_DIM = 384
INPUT_SIZE = 224


@dataclass
class CoarseFeatures:
    grid: torch.Tensor               # (C, h, w) float32: features (C = 384) or coefficients (C = d)
    class_token: np.ndarray          # (384,) float32
    basis: torch.Tensor | None = None   # (384, d): feature = basis @ coefficients; None = grid is 384-D

    def full_grid(self) -> torch.Tensor:
        """(384, h, w) features on the coarse grid."""
        if self.basis is None:
            return self.grid
        d, h, w = self.grid.shape
        return (self.basis @ self.grid.reshape(d, h * w)).reshape(FEATURE_DIM, h, w)


class Backbone:
    name = "base"
    dim = FEATURE_DIM
    input_size = INPUT_SIZE

    def __call__(self, rgb224: np.ndarray) -> CoarseFeatures:
        raise NotImplementedError

    @property
    def signature(self) -> str:
        """What a head trained on this backbone's features depends on (checkpoints keep it)."""
        return self.name

    @property
    def token_signature(self) -> str:
        """What the class token depends on (names cached tokens); the signature unless a backbone says more."""
        return self.signature

    @staticmethod
    def prepare(rgb: np.ndarray) -> np.ndarray:
        """Any HxWx3 uint8 image -> the 224x224 network input (area resize)."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise UserError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")
        if rgb.dtype != np.uint8:
            rgb = np.clip(rgb, 0, 255).astype(np.uint8)
        if rgb.shape[:2] == (INPUT_SIZE, INPUT_SIZE):
            return np.ascontiguousarray(rgb)
        return cv2.resize(rgb, (INPUT_SIZE, INPUT_SIZE), interpolation=cv2.INTER_AREA)
