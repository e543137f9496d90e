"""DINOv2 ViT-S/14 written against the official `dinov2_vits14_pretrain.pth` key layout.

No timm / torchvision (paper Sec. III-A). The state dict matches the official checkpoint key for
key and shape for shape: cls_token [1,1,384], pos_embed [1,1370,384] (37x37 grid + class),
mask_token [1,384], patch_embed.proj.{weight [384,3,14,14], bias}, blocks.{0..11}.{norm1,
attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma}, norm. LayerNorm eps 1e-6,
qkv bias on. Position embeddings are interpolated bicubically to the input's patch grid (16x16 for
224) exactly as the official model does it. Speed and precision: DinoV2Backbone. Output: patch
tokens and class token after the final norm.

Weights, in this order: an explicit file (`--backbone-weights PATH`), the torch hub cache
(`<torch.hub.get_dir()>/checkpoints/dinov2_vits14_pretrain.pth`), a download of the official URL
when the machine is online (fails fast when not); otherwise a UserError says where to put the file.
"""
from __future__ import annotations

import os
import socket
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import UserError
from .base import FEATURE_DIM, INPUT_SIZE, Backbone, CoarseFeatures

WEIGHTS_FILE = "dinov2_vits14_pretrain.pth"
WEIGHTS_URL = "https://dl.fbaipublicfiles.com/dinov2/dinov2_vits14/dinov2_vits14_pretrain.pth"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
PATCH = 14
DEPTH = 12
HEADS = 6
PRETRAIN_GRID = 37       # 518 / 14
POS_OFFSET = 0.1         # the official interpolate_offset (a historical kludge kept for its weights)


class LayerScale(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), 1e-5))

    def forward(self, x):
        return x * self.gamma


def _linear(mod: nn.Linear, x: torch.Tensor, lowp: torch.dtype | None) -> torch.Tensor:
    """mod(x), or with lowp (bf16) x and a cached bf16 copy of the weights (output in lowp). The
    copy is remade when the weights change (their in-place version counter)."""
    if lowp is None:
        return mod(x)
    key = (lowp, mod.weight._version, mod.bias._version, mod.weight.data_ptr())
    cached = mod.__dict__.get("_lowp")
    if cached is None or cached[0] != key:
        cached = (key, mod.weight.detach().to(lowp), mod.bias.detach().to(lowp))
        mod.__dict__["_lowp"] = cached
    return F.linear(x.to(lowp), cached[1], cached[2])


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x, lowp: torch.dtype | None = None):
        B, N, C = x.shape
        qkv = _linear(self.qkv, x, lowp).reshape(B, N, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)
        x = self.attend(qkv[0], qkv[1], qkv[2], lowp)
        return _linear(self.proj, x.transpose(1, 2).reshape(B, N, C), lowp)

    @staticmethod
    def attend(q, k, v, lowp: torch.dtype | None = None):
        """(B, h, N, d) each -> (B, h, N, d); heads are independent."""
        if lowp is None:
            return F.scaled_dot_product_attention(q, k, v)
        # scores in lowp, softmax in fp32 (torch's CPU flash kernel was 3x slower in bf16)
        a = torch.matmul(q * (q.shape[-1] ** -0.5), k.transpose(-2, -1))
        return torch.matmul(torch.softmax(a.float(), dim=-1).to(lowp), v)


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x, lowp: torch.dtype | None = None):
        return _linear(self.fc2, F.gelu(_linear(self.fc1, x, lowp)), lowp)


class Block(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, heads)
        self.ls1 = LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, 4 * dim)
        self.ls2 = LayerScale(dim)

    def forward(self, x, lowp: torch.dtype | None = None):
        """The residual stream and the norms stay fp32; with lowp only the matrix products
        (and GELU) run in it."""
        x = x + self.ls1(self.attn(self.norm1(x), lowp).float())
        return x + self.ls2(self.mlp(self.norm2(x), lowp).float())


class PatchEmbed(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=PATCH, stride=PATCH)

    def forward(self, x):
        return self.proj(x).flatten(2).transpose(1, 2)


class DinoViTS14(nn.Module):
    def __init__(self, dim: int = FEATURE_DIM, depth: int = DEPTH, heads: int = HEADS):
        super().__init__()
        self.patch_embed = PatchEmbed(dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, PRETRAIN_GRID * PRETRAIN_GRID + 1, dim))
        self.mask_token = nn.Parameter(torch.zeros(1, dim))
        self.blocks = nn.ModuleList([Block(dim, heads) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self._pos_cache: dict = {}

    def init_random(self, generator: torch.Generator) -> DinoViTS14:
        """Random weights (for tests and timing), deterministic given the generator."""
        with torch.no_grad():
            for name, p in self.named_parameters():
                if name.endswith("gamma"):
                    p.fill_(0.1)
                elif p.ndim == 1 and "norm" in name and name.endswith("weight"):
                    p.fill_(1.0)
                elif p.ndim == 1:
                    p.zero_()
                else:
                    p.copy_(torch.randn(p.shape, generator=generator) * 0.02)
        self._pos_cache.clear()
        return self

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        self._pos_cache.clear()
        return super().load_state_dict(state_dict, strict=strict, assign=assign)

    def interpolated_pos_embed(self, gh: int, gw: int) -> torch.Tensor:
        """(1, 1 + gh * gw, 384): the class position and the 37x37 patch positions resampled to a
        gh x gw grid the way the official model does it (dinov2/models/vision_transformer.py,
        interpolate_pos_encoding with its defaults interpolate_offset=0.1, antialias=False):
        bicubic with scale factors ((gh + 0.1) / 37, (gw + 0.1) / 37), which sets the sampling
        positions (src = (dst + 0.5) * 37 / (g + 0.1) - 0.5), not `size=(gh, gw)` (whose positions
        are (dst + 0.5) * 37 / g - 0.5, up to ~0.2 source cells away). The 37x37 grid is used as
        it is (tests/perception/test_dinov2.py checks both against an independent bicubic)."""
        key = (gh, gw)
        if key not in self._pos_cache:
            pe = self.pos_embed.detach().float()
            cls, patch = pe[:, :1], pe[:, 1:]
            n = int(round(patch.shape[1] ** 0.5))
            if (gh, gw) != (n, n):
                patch = patch.reshape(1, n, n, -1).permute(0, 3, 1, 2)
                patch = F.interpolate(patch, scale_factor=((gh + POS_OFFSET) / n, (gw + POS_OFFSET) / n),
                                      mode="bicubic", align_corners=False, antialias=False)
                if tuple(patch.shape[-2:]) != (gh, gw):
                    raise RuntimeError(f"position embedding resampled to {tuple(patch.shape[-2:])}, not {(gh, gw)}")
                patch = patch.permute(0, 2, 3, 1).reshape(1, gh * gw, -1)
            self._pos_cache[key] = torch.cat([cls, patch], dim=1)
        return self._pos_cache[key]

    def forward(self, x: torch.Tensor, lowp: torch.dtype | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, 3, H, W) normalised -> (patch tokens (B, gh, gw, 384), class token (B, 384)).
        lowp=torch.bfloat16: the blocks' matrix products in bf16 (see DinoV2Backbone)."""
        B, _, H, W = x.shape
        gh, gw = H // PATCH, W // PATCH
        t = self.patch_embed(x)
        t = torch.cat([self.cls_token.expand(B, -1, -1), t], dim=1) + self.interpolated_pos_embed(gh, gw)
        for blk in self.blocks:
            t = blk(t, lowp)
        t = self.norm(t)
        return t[:, 1:].reshape(B, gh, gw, -1), t[:, 0]


def cached_weights_path() -> Path | None:
    p = Path(torch.hub.get_dir()) / "checkpoints" / WEIGHTS_FILE
    return p if p.is_file() else None


def _online(host: str = "dl.fbaipublicfiles.com", timeout: float = 3.0) -> bool:
    try:
        with socket.create_connection((host, 443), timeout=timeout):
            return True
    except OSError:
        return False


def load_weights(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such DINOv2 weights file")
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, truncated files
        raise UserError(f"{path}: cannot read DINOv2 weights ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if isinstance(sd, dict) and "model" in sd and isinstance(sd["model"], dict):
        sd = sd["model"]
    if not isinstance(sd, dict):
        raise UserError(f"{path}: not a state dict")
    return sd


def resolve_weights(weights: str | os.PathLike | None, allow_download: bool = True) -> dict:
    if weights is not None:
        return load_weights(weights)
    cached = cached_weights_path()
    if cached is not None:
        return load_weights(cached)
    target = Path(torch.hub.get_dir()) / "checkpoints" / WEIGHTS_FILE
    if allow_download and _online():
        try:
            return torch.hub.load_state_dict_from_url(WEIGHTS_URL, map_location="cpu", weights_only=True, progress=False)
        except Exception as exc:
            raise UserError(f"DINOv2 weights download failed ({type(exc).__name__}); put "
                            f"{WEIGHTS_FILE} at {target} or pass --backbone-weights PATH") from None
    raise UserError(f"no DINOv2 weights: put {WEIGHTS_FILE} (from {WEIGHTS_URL}) at {target} "
                    f"or pass --backbone-weights PATH (or use --backbone embedded)")


PRECISIONS = ("auto", "bf16", "fp32")
SQUARE_INPUT = (INPUT_SIZE, INPUT_SIZE)
ASPECT_INPUT = (224, 392)        # the 240x424 camera's aspect with sides a multiple of 14: a 16x28 grid


def bf16_supported() -> bool:
    """Whether oneDNN runs bf16 matrix products natively here (AVX512-BF16 / AMX CPUs)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except Exception:           # noqa: BLE001 - a build without the op: fp32
        return False


class DinoV2Backbone(Backbone):
    """Frozen DINOv2 ViT-S/14: a (gh, gw) patch grid of 384-D tokens + the class token.

    input_shape: the network input (H, W), sides multiples of 14; (224, 224) (paper Sec. III-A,
    the camera frame squashed 1.77x horizontally: a 16x16 grid) or e.g. ASPECT_INPUT (224, 392,
    the frame's aspect kept: 16x28, ~1.9x the ViT's cost).
    precision: "fp32" (bit for bit the official model), "bf16" (the blocks' matrix products in
    bf16, norms and the residual stream in fp32: ~3x faster on a CPU with native bf16, patch
    tokens within ~0.1% relative), "auto" = bf16 where oneDNN has native bf16, else fp32.
    """
    name = "dinov2-vits14"

    def __init__(self, weights: str | os.PathLike | None = None, allow_download: bool = True,
                 model: DinoViTS14 | None = None, precision: str = "auto",
                 input_shape: tuple[int, int] = SQUARE_INPUT):
        if precision not in PRECISIONS:
            raise UserError(f"DINOv2 precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        h, w = (int(v) for v in input_shape)
        if h < PATCH or w < PATCH or h % PATCH or w % PATCH:
            raise UserError(f"DINOv2 input {h}x{w}: each side must be a positive multiple of {PATCH}")
        if model is None:
            sd = resolve_weights(weights, allow_download=allow_download)
            model = DinoViTS14()
            try:
                model.load_state_dict(sd, strict=True)
            except RuntimeError as exc:
                first = str(exc).splitlines()[0:2]
                raise UserError(f"DINOv2 weights do not match ViT-S/14: {' '.join(first)[:300]}") from None
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self._mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
        self._std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
        self.precision = ("bf16" if bf16_supported() else "fp32") if precision == "auto" else precision
        self.input_shape = (h, w)
        self.grid_shape = (h // PATCH, w // PATCH)      # known before the backbone runs (model.features)

    @classmethod
    def random(cls, seed: int = 0, **kwargs) -> DinoV2Backbone:
        return cls(model=DinoViTS14().init_random(torch.Generator().manual_seed(seed)), **kwargs)

    @property
    def signature(self) -> str:
        """A head trained on one input shape's features does not fit another's (the precision
        changes features by ~0.1%: not part of it)."""
        return self.name if self.input_shape == SQUARE_INPUT else f"{self.name}:{self.input_shape[0]}x{self.input_shape[1]}"

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """Any HxWx3 uint8 image -> the network input at input_shape (area resize)."""
        return _resize_to(rgb, self.input_shape)

    def __call__(self, rgb: np.ndarray) -> CoarseFeatures:
        rgb = self.prepare(rgb)
        x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float().div_(255.0)
        x = (x - self._mean) / self._std
        with torch.no_grad():
            patches, cls = self.model(x, torch.bfloat16 if self.precision == "bf16" else None)
        grid = patches[0].permute(2, 0, 1).contiguous().clone()
        return CoarseFeatures(grid, cls[0].numpy().astype(np.float32).copy(), None)


def _resize_to(rgb: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Backbone.prepare at any (H, W)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise UserError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    if rgb.shape[:2] == tuple(shape):
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
