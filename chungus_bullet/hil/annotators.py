"""Annotators: who answers a pair request (paper Sec. III-C; HiL API in docs/ARCHITECTURE.md).

One interface, three implementations:
- ``TerminalAnnotator``: a person, in the prompt_toolkit labelling app (``hil/tui.py``);
- ``OracleAnnotator``: answers from the ground-truth traversability (equal within 0.1), with
  optional seeded label noise;
- ``ReplayAnnotator``: answers from a recorded label file (a session's ``labels.jsonl`` or a
  reference CSV), for regression tests.

``annotate(request) -> PairLabel | None`` answers one pair (None = the user quit).
``annotate_image(requests, on_confirm, on_undo)`` answers all pairs of one novel image; the loop
calls this one. Scripted annotators answer the pairs in turn; the terminal app shows them in one
session so ``u`` can undo the last confirmed pair of the image. ``on_confirm(request, label,
seconds)`` is called as each label is confirmed (the session store fsyncs it there),
``on_undo(request, label)`` when one is taken back.

``cost_per_label``: seconds charged to the episode clock per label. Scripted annotators charge the
paper's measured human cost (1.5 s; 3.3 s when the annotator chooses the pixels, i.e. manual);
``None`` means "charge the measured wall time" (a person at the terminal).
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np

from ..errors import UserError
from ..labels import EQUAL_TOLERANCE, PairLabel, read_csv, relation_from_values
from ..seeding import SeedTree

HUMAN_COST_S = 1.5          # [s] per label, pixels chosen by the selector (paper Sec. IV-C)
HUMAN_COST_MANUAL_S = 3.3   # [s] per label when the annotator also chooses the pixels

ANNOTATORS = ("terminal", "oracle", "replay")


@dataclass
class PairRequest:
    image_a: str
    rgb_a: np.ndarray
    xa: int
    ya: int
    image_b: str
    rgb_b: np.ndarray
    xb: int
    yb: int
    predicted_t: int            # label the UI starts from (network prediction)
    index: int                  # 0-based position of this pair among the image's pairs
    total: int                  # "pair index+1 of total"
    strategy: str
    gt_a: float | None = None   # ground truth at the pixels, only for the oracle
    gt_b: float | None = None
    # optional extras (defaults keep the contract's constructor working)
    pred_a: np.ndarray | None = None     # (H, W) predicted traversability, for the `p` overlay
    pred_b: np.ndarray | None = None
    valid_a: np.ndarray | None = None    # (H, W) bool pickable pixels (manual mode)
    valid_b: np.ndarray | None = None
    gt_map_a: np.ndarray | None = None   # (H, W) ground truth (oracle in manual mode)
    gt_map_b: np.ndarray | None = None
    frame_id: str | None = None          # the novel frame this pair belongs to
    reason: str = "novel"                # why the robot asked (hil.asks.Reason's value): novel |
                                         #     unfamiliar | reroute (pixel a closed the robot's way)

    @property
    def intra(self) -> bool:
        return self.image_a == self.image_b

    @property
    def manual(self) -> bool:
        return self.strategy == "manual"

    def label(self, t: int, xa: int | None = None, ya: int | None = None,
              xb: int | None = None, yb: int | None = None) -> PairLabel:
        return PairLabel(self.image_a, int(self.xa if xa is None else xa), int(self.ya if ya is None else ya),
                         self.image_b, int(self.xb if xb is None else xb), int(self.yb if yb is None else yb), int(t))


OnConfirm = Callable[[PairRequest, PairLabel, float], None]
OnUndo = Callable[[PairRequest, PairLabel], None]


class Annotator(Protocol):
    cost_per_label: float | None

    def annotate(self, request: PairRequest) -> PairLabel | None: ...

    def annotate_image(self, requests: Sequence[PairRequest], on_confirm: OnConfirm | None = None,
                       on_undo: OnUndo | None = None) -> list[PairLabel] | None: ...


class _Scripted:
    """Shared annotate_image for annotators that answer without a person."""

    cost_per_label: float | None = HUMAN_COST_S

    def charged_cost(self, request: PairRequest) -> float:
        return HUMAN_COST_MANUAL_S if request.manual else HUMAN_COST_S

    def annotate(self, request: PairRequest) -> PairLabel | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        out = []
        for req in requests:
            lab = self.annotate(req)
            if lab is None:
                return None
            if on_confirm is not None:
                on_confirm(req, lab, self.charged_cost(req))
            out.append(lab)
        return out


class OracleAnnotator(_Scripted):
    """Answers from the ground truth: t = relation_from_values(gt_a, gt_b, 0.1).

    label_noise: probability that an answer is replaced by one of the two other relations,
    drawn from a stream named after the pair (so a resumed session gets the same answers).
    In manual mode the oracle also picks the second pixel, as a person would: one whose ground
    truth differs from the first pixel's by more than the equality tolerance, when there is one."""

    def __init__(self, label_noise: float = 0.0, seed: int = 0, tolerance: float = EQUAL_TOLERANCE):
        if not 0.0 <= label_noise <= 1.0:
            raise UserError(f"--label-noise must be in [0, 1], got {label_noise}")
        self.label_noise = float(label_noise)
        self.tolerance = float(tolerance)
        self.rngs = SeedTree(seed)

    def _rng(self, req: PairRequest) -> np.random.Generator:
        return self.rngs.generator(f"oracle/{req.image_a}/{req.image_b}/{req.index}")

    def annotate(self, request: PairRequest) -> PairLabel | None:
        rng = self._rng(request)
        xa, ya, xb, yb = request.xa, request.ya, request.xb, request.yb
        gt_a, gt_b = request.gt_a, request.gt_b
        if request.manual and request.gt_map_b is not None and gt_a is not None:
            xb, yb, gt_b = self._pick_contrast(request, rng, gt_a)
        if gt_a is None or gt_b is None:
            raise UserError("the oracle annotator needs ground-truth traversability; these frames have none "
                            "(use a world, or --annotator terminal|replay)")
        t = relation_from_values(float(gt_a), float(gt_b), self.tolerance)
        if self.label_noise > 0 and rng.random() < self.label_noise:
            t = int(rng.choice([v for v in (-1, 0, 1) if v != t]))
        return request.label(t, xa, ya, xb, yb)

    def _pick_contrast(self, req: PairRequest, rng, gt_a: float):
        gmap = req.gt_map_b
        valid = req.valid_b if req.valid_b is not None else np.ones(gmap.shape, bool)
        cand = valid & (np.abs(gmap - gt_a) > self.tolerance)
        if req.intra:
            h, w = gmap.shape
            yy, xx = np.ogrid[:h, :w]
            cand &= (xx - req.xa) ** 2 + (yy - req.ya) ** 2 >= 40 ** 2
        ys, xs = np.nonzero(cand)
        if len(xs) == 0:
            return req.xb, req.yb, req.gt_b
        i = int(rng.integers(len(xs)))
        return int(xs[i]), int(ys[i]), float(gmap[ys[i], xs[i]])


class ReplayAnnotator(_Scripted):
    """Answers from a recorded label file: a session's labels.jsonl (undo records applied) or a
    reference CSV. A request is matched by its exact pixels; failing that (manual sessions, where
    the person moved the crosshairs) by (image_a, image_b, pair index) from a labels.jsonl."""

    def __init__(self, path: str | os.PathLike, cost_per_label: float = HUMAN_COST_S):
        path = Path(path)
        if path.is_dir():
            path = path / "labels.jsonl"
        if not path.exists():
            raise UserError(f"{path}: no such replay file")
        self.path = path
        self.cost_per_label = cost_per_label
        self.by_pixels: dict[tuple, PairLabel] = {}
        self.by_index: dict[tuple, PairLabel] = {}
        if path.suffix == ".csv":
            labels = read_csv(path)
            for lab in labels:
                self.by_pixels[(lab.image_a, lab.xa, lab.ya, lab.image_b, lab.xb, lab.yb)] = lab
        else:
            from .session import read_label_records
            for rec in read_label_records(path):
                lab = rec.label
                self.by_pixels[(lab.image_a, lab.xa, lab.ya, lab.image_b, lab.xb, lab.yb)] = lab
                self.by_index[(lab.image_a, lab.image_b, rec.pair)] = lab
        if not self.by_pixels:
            raise UserError(f"{path}: the replay file holds no labels")

    def annotate(self, request: PairRequest) -> PairLabel | None:
        key = (request.image_a, request.xa, request.ya, request.image_b, request.xb, request.yb)
        lab = self.by_pixels.get(key)
        if lab is None:
            lab = self.by_index.get((request.image_a, request.image_b, request.index))
        if lab is None:
            raise UserError(f"{self.path}: no recorded label for pair {request.index + 1} of image "
                            f"{request.image_a} (pixels {request.xa},{request.ya} / {request.image_b} "
                            f"{request.xb},{request.yb}); was it recorded with the same seed and selection?")
        return lab


class TerminalAnnotator:
    """A person at the terminal: one prompt_toolkit full-screen app per novel image."""

    cost_per_label: float | None = None  # charge the measured wall time

    def __init__(self, mode: str = "auto", show_image: str | os.PathLike | None = None,
                 input=None, output=None, check_terminal: bool = True):
        from .tui import check_terminal as _check, resolve_mode
        self.mode = resolve_mode(mode)
        self.show_image = Path(show_image) if show_image else None
        self.input = input
        self.output = output
        if check_terminal and input is None and output is None:
            _check(sys.stdin, sys.stdout)
        self.started = None

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        from .tui import run_label_app
        import time
        if self.started is None:
            self.started = time.monotonic()
        return run_label_app(list(requests), on_confirm=on_confirm, on_undo=on_undo, mode=self.mode,
                             show_image=self.show_image, input=self.input, output=self.output,
                             session_started=self.started)

    def annotate(self, request: PairRequest) -> PairLabel | None:
        out = self.annotate_image([request])
        return None if out is None else out[0]


def make_annotator(name: str, *, label_noise: float = 0.0, seed: int = 0, replay_file=None,
                   mode: str = "auto", show_image=None) -> "Annotator":
    if name == "oracle":
        return OracleAnnotator(label_noise=label_noise, seed=seed)
    if name == "replay":
        if not replay_file:
            raise UserError("--annotator replay needs --replay-file FILE (a session's labels.jsonl or a pair-label CSV)")
        return ReplayAnnotator(replay_file)
    if name == "terminal":
        return TerminalAnnotator(mode=mode, show_image=show_image)
    raise UserError(f"unknown annotator {name!r}; choose one of {', '.join(ANNOTATORS)}")

