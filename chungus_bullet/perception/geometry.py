"""Monocular surface-orientation channels for the embedded backbone (backbone "embedded-geo").

The embedded filter bank sees colour and texture only: a sandy rock looks like the dirt path
beside it, a grey warehouse wall like the grey floor. DINOv2 separates such things because it
was pretrained on millions of images; nothing here can be downloaded. This module is the
pretraining we *can* do offline: a small network that predicts, from the filter bank alone
(RGB only at run time), how much a pixel's surface faces up - trained self-supervised on the
robot's own RGB-D frames rendered in fresh procedural worlds, with no human labels and no
ground-truth traversability or class ids.

    target  "groundness" g = |n_z|, the vertical component of the world-frame surface normal
            from the depth image (1: floor, asphalt, a shelf's top; 0: a wall, a rock's flank, a
            trunk), averaged over each 4x4 cell of the 56x56 grid; sky is ignored
    option  "raisedness" r = clip(z / RAISED_RANGE, 0, 1) as a second output
            (tools/train_geometry.py --raised): the height of the depth point above the ground
            plane z = 0 the wheels stand on (0: ground; a 15 cm curb or parking block 0.5 - its
            flat top has g = 1 like the road, only r tells them apart; walls, trunks, cars 1)
    input   the 30 filter-bank channels at the cell and its 8 neighbours 2 cells away (270 values,
            standardised with the training set's statistics)
    net     270 -> 64 -> ReLU -> 16 -> ReLU -> 1 (2 with raisedness) -> sigmoid
    output  17 extra channels on the 56x56 grid (18 with raisedness): GROUND_SCALE * each output
            and the 16 hidden units, standardised by their training-set mean and std
            (HIDDEN_SCALE each). The backbone reads the output count from the weights file.

The weights ship as `assets/embedded_geo/geometry.pt` (~80 KB, groundness only), made by
`tools/train_geometry.py` (deterministic: one seed).

Measured (docs/RESULTS.md): heads trained on HiL-sized label sets (tools/diag_fewshot.py at 709ed89, 15
images x 2 pairs per environment) disagree with the oracle about half as often as on the filter
bank alone (HDR_0.1 0.131 vs 0.252; unequal pairs' HDR_0.5 0.282 vs 0.586), so it is what "auto"
takes when no DINOv2 weights are present. The raisedness output cuts the unequal pairs' HDR_0.5
further offline (0.274 -> 0.177, 20 images, mean of 4 environments x 12 subsets; Big CHUNGUS's
validation HDR_0.5 0.053 -> 0.044), but CHUNGUS with it failed more night episodes (night park
2/4 on seeds 0-3 and dark lot 4/5 on seeds 0-3 and 5, against 9/10 and 10/10 on seeds 0-9
without it; with the second image at frame 3, 7/10 and 8/10), so it is not shipped. A
prediction costs ~12 ms more than the filter bank alone (110 vs 98 ms quiet,
benchmarks/bench_perception.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..errors import UserError

DILATION = 2                 # neighbour offset [cells]
HIDDEN = (64, 16)
GROUND_SCALE = 4.0           # weight of each predicted channel (groundness, raisedness) among the filter bank's
HIDDEN_SCALE = 1.0           # std of each standardised hidden channel
RAISED_RANGE = 0.3           # [m] raisedness target = clip(height above the ground / RAISED_RANGE, 0, 1)
N_OUTPUTS = 1                # what the shipped net predicts: groundness (train_geometry.py --raised: raisedness too)
N_CHANNELS = N_OUTPUTS + HIDDEN[-1]  # channels the shipped net adds (a weights file with n outputs adds n + 16)


def default_weights_path() -> Path:
    return Path(__file__).resolve().parents[2] / "assets" / "embedded_geo" / "geometry.pt"


def neighbourhood(ch: np.ndarray, dilation: int = DILATION) -> np.ndarray:
    """(d, n, n) -> (9 d, n, n): each cell's channels and those of its 8 neighbours `dilation`
    cells away (edge-replicated at the border), in row-major offset order."""
    k = dilation
    c = np.pad(ch, ((0, 0), (k, k), (k, k)), mode="edge")
    h, w = ch.shape[1:]
    return np.concatenate([c[:, k + dy: k + dy + h, k + dx: k + dx + w]
                           for dy in (-k, 0, k) for dx in (-k, 0, k)])


def groundness_target(points_world: np.ndarray, invalid: np.ndarray, blur_sigma: float = 1.5) -> np.ndarray:
    """|n_z| of the surface normal per pixel from (H, W, 3) world points; NaN where `invalid`
    (sky, no depth) or where the normal is undefined."""
    import cv2

    P = np.asarray(points_world, np.float32)
    P = np.where(np.isfinite(P), P, 0.0).astype(np.float32)
    P = cv2.GaussianBlur(P, (0, 0), blur_sigma)
    n = np.cross(np.gradient(P, axis=1), np.gradient(P, axis=0))
    norm = np.linalg.norm(n, axis=2)
    g = np.abs(n[..., 2]) / np.maximum(norm, 1e-9)
    g[np.asarray(invalid, bool) | (norm < 1e-9)] = np.nan
    return g.astype(np.float32)


def raisedness_target(points_world: np.ndarray, invalid: np.ndarray, ground_z: float = 0.0) -> np.ndarray:
    """Height above the ground plane per pixel, clip((z - ground_z) / RAISED_RANGE, 0, 1), from (H, W, 3)
    world points; NaN where `invalid`. The worlds' ground is the plane z = 0 the robot's wheels
    stand on: a curb's or a parking block's flat top is raised (0.4-0.5) where its groundness is 1."""
    P = np.asarray(points_world, np.float32)
    r = np.clip((P[..., 2] - ground_z) / RAISED_RANGE, 0.0, 1.0)
    r[np.asarray(invalid, bool) | ~np.isfinite(P[..., 2])] = np.nan
    return r.astype(np.float32)


class GeometryNet(nn.Module):
    def __init__(self, n_in: int, n_out: int = N_OUTPUTS):
        super().__init__()
        self.fc1 = nn.Linear(n_in, HIDDEN[0])
        self.fc2 = nn.Linear(HIDDEN[0], HIDDEN[1])
        self.out = nn.Linear(HIDDEN[1], n_out)
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("h_mean", torch.zeros(HIDDEN[1]))
        self.register_buffer("h_std", torch.ones(HIDDEN[1]))

    def hidden(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.x_mean) / self.x_std
        return torch.relu(self.fc2(torch.relu(self.fc1(x))))

    @property
    def n_outputs(self) -> int:
        return int(self.out.out_features)

    @property
    def n_channels(self) -> int:
        return self.n_outputs + HIDDEN[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, n_in) -> (N, n_outputs) predictions in [0, 1] (groundness, then raisedness)."""
        return torch.sigmoid(self.out(self.hidden(x)))

    @torch.no_grad()
    def channels(self, ch: np.ndarray) -> np.ndarray:
        """(d, n, n) filter bank -> (n_channels, n, n) float32 extra channels."""
        d, h, w = ch.shape
        x = torch.from_numpy(np.ascontiguousarray(neighbourhood(ch).reshape(9 * d, h * w).T))
        hid = self.hidden(x)
        g = torch.sigmoid(self.out(hid))
        hs = (hid - self.h_mean) / self.h_std * HIDDEN_SCALE
        out = torch.cat([g * GROUND_SCALE, hs], dim=1)
        return out.T.reshape(self.n_channels, h, w).numpy()


def load_geometry(path: str | Path | None = None, n_in: int | None = None) -> GeometryNet:
    path = Path(path) if path is not None else default_weights_path()
    if not path.is_file():
        raise UserError(f"{path}: geometry weights missing (make them with tools/train_geometry.py)")
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
        net = GeometryNet(int(sd["fc1.weight"].shape[1]), int(sd["out.weight"].shape[0]))
        net.load_state_dict(sd)
    except Exception as exc:      # a file that is not ours: one line, not a traceback
        raise UserError(f"{path}: not a geometry weights file ({type(exc).__name__})") from None
    if n_in is not None and net.fc1.in_features != n_in:
        raise UserError(f"{path}: geometry weights take {net.fc1.in_features} inputs, the filter bank gives {n_in}")
    net.eval()
    return net


def train_geometry(X: np.ndarray, y: np.ndarray, steps: int = 3000, batch: int = 4096, lr: float = 3e-3,
                   seed: int = 0, log=None) -> tuple[GeometryNet, dict]:
    """Fit the net on (N, 9 d) inputs and (N,) or (N, k) targets in [0, 1] (MSE, Adam; NaN = no
    target for that output); 10% held out. Returns the net (with its input and hidden statistics
    set) and {train_mse, val_mse, val_var} (per output when k > 1)."""
    g = torch.Generator().manual_seed(seed)
    X = torch.from_numpy(np.ascontiguousarray(X, dtype=np.float32))
    y = np.asarray(y, dtype=np.float32)
    y = torch.from_numpy(np.ascontiguousarray(y.reshape(len(y), -1)))
    known = torch.isfinite(y)
    y = torch.where(known, y, torch.zeros(()))
    w = known.float()
    full = bool(known.all())          # every target known: the plain mean (as the groundness-only net was fit)
    n = X.shape[0]
    perm = torch.randperm(n, generator=g)
    va, tr = perm[: n // 10], perm[n // 10:]
    torch.manual_seed(seed)
    net = GeometryNet(X.shape[1], y.shape[1])
    net.x_mean.copy_(X[tr].mean(0))
    net.x_std.copy_(X[tr].std(0) + 1e-6)
    opt = torch.optim.Adam(net.parameters(), lr)
    loss = torch.zeros(())
    for step in range(steps):
        b = tr[torch.randint(len(tr), (batch,), generator=g)]
        err = (net(X[b]) - y[b]) ** 2
        loss = err.mean() if full else (err * w[b]).sum() / w[b].sum().clamp_min(1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if log is not None and (step % 500 == 0 or step == steps - 1):
            log(f"step {step}: train mse {loss.item():.5f}")
    with torch.no_grad():
        wv = w[va]
        val_mse = ((((net(X[va]) - y[va]) ** 2) * wv).sum(0) / wv.sum(0).clamp_min(1.0)).tolist()
        ym = (y[va] * wv).sum(0) / wv.sum(0).clamp_min(1.0)
        val_var = ((((y[va] - ym) ** 2) * wv).sum(0) / wv.sum(0).clamp_min(1.0)).tolist()
        H = torch.cat([net.hidden(X[tr[i:i + 65536]]) for i in range(0, len(tr), 65536)])
        net.h_mean.copy_(H.mean(0))
        net.h_std.copy_(H.std(0) + 1e-3)
    net.eval()
    one = len(val_mse) == 1
    return net, {"train_mse": float(loss.item()), "val_mse": val_mse[0] if one else val_mse,
                 "val_var": val_var[0] if one else val_var}
