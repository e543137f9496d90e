"""Annotators: who answers a pair request (paper Sec. III-C; docs/ARCHITECTURE.md, "Annotators").

One interface, three built-in implementations, and any class of yours (`load_annotator`,
`run --annotator mypkg.module:MyAnnotator`; examples/ has two):
- ``TerminalAnnotator``: a person, in the prompt_toolkit labelling app (``hil/tui.py``);
- ``OracleAnnotator``: answers from the ground-truth traversability (equal within 0.1), with
  optional seeded label noise;
- ``ReplayAnnotator``: answers from a recorded label file (a session's ``labels.jsonl`` or a
  reference CSV), for regression tests.

``annotate(request)`` answers one pair: a PairLabel (``request.label(t)``, or with other pixels in
manual mode), or just ``t`` (-1: pixel a is more traversable, 0: equal, 1: pixel b is), ``SKIP``
(no label for this pair: cannot tell) or None (quit: every label confirmed so far is kept).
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..errors import UserError
from ..labels import EQUAL_TOLERANCE, PairLabel, read_csv, relation_from_values
from ..seeding import SeedTree
from .asks import SKIP

HUMAN_COST_S = 1.5          # [s] per label, pixels chosen by the selector (paper Sec. IV-C)
HUMAN_COST_MANUAL_S = 3.3   # [s] per label when the annotator also chooses the pixels

ANNOTATORS = ("terminal", "oracle", "replay")


class AnnotatorError(UserError):
    """An annotator failed or answered something that is not an answer (one line)."""


@dataclass
class PairRequest:
    """One question: how do pixel a (xa, ya) of image a and pixel b of image b compare?

    An intra pair has both pixels in the new image, a cross pair compares the new image's pixel a
    with pixel b of an image labelled earlier. With strategy "manual" the annotator chooses the
    pixels (the given ones are starting points). `reason` says why the robot asked."""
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
    depth_a: np.ndarray | None = None    # (H, W) metres along the optical axis (None: not known)
    depth_b: np.ndarray | None = None
    frame_id: str | None = None          # the novel frame this pair belongs to
    context: str = ""                    # what the prompt says about the ask (image n, labels so far, why)
    reason: str = "novel"                # why the robot asked (hil.asks.Reason's value): novel |
                                         #     unfamiliar | reroute (pixel a closed the robot's way)
    labels_before: int | None = None     # the session's labels before this image's first pair (the
                                         #     prompt counts on with each pair confirmed here)
    redraw: Callable[[], PairRequest] | None = None   # a fresh pair for this slot (the UI's `n`)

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


def as_answer(answer, request: PairRequest, who: str = "the annotator"):
    """A PairLabel, SKIP or None from what `annotate` returned (a PairLabel, -1 / 0 / 1, SKIP or
    None); anything else is an AnnotatorError."""
    if answer is None or answer is SKIP:
        return answer
    if isinstance(answer, PairLabel):
        if answer.t not in (-1, 0, 1):
            raise AnnotatorError(f"{who} answered t = {answer.t!r} for pair {request.index + 1} of image "
                                 f"{request.image_a}; a label's t is -1, 0 or 1")
        return answer
    if isinstance(answer, (int, np.integer)) and not isinstance(answer, bool) and int(answer) in (-1, 0, 1):
        return request.label(int(answer))
    raise AnnotatorError(f"{who} answered {answer!r} for pair {request.index + 1} of image {request.image_a}; "
                         "expected a PairLabel, -1 / 0 / 1, SKIP or None")


class ScriptedAnnotator:
    """Base class of annotators that answer without a person: implement `annotate(request)`
    (see the module docstring for what it may return). Each label is charged the paper's human
    cost to the episode clock (1.5 s; 3.3 s when the annotator chose the pixels: manual)."""

    cost_per_label: float | None = HUMAN_COST_S

    def charged_cost(self, request: PairRequest) -> float:
        return HUMAN_COST_MANUAL_S if request.manual else HUMAN_COST_S

    def annotate(self, request: PairRequest):  # pragma: no cover - abstract
        raise NotImplementedError

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        out = []
        for req in requests:
            lab = as_answer(self.annotate(req), req, getattr(self, "name", type(self).__name__))
            if lab is None:
                return None
            if lab is not SKIP and on_confirm is not None:
                on_confirm(req, lab, self.charged_cost(req))
            out.append(lab)
        return out


class OracleAnnotator(ScriptedAnnotator):
    """Answers from the ground truth: t = relation_from_values(gt_a, gt_b, 0.1).

    label_noise: probability that an answer is replaced by one of the two other relations,
    drawn from a stream named after the pair (so a resumed session gets the same answers).
    In manual mode (`selection = "manual"`: the annotator chooses the pixels) it picks them as a
    person looking at the prediction overlay would (`_pick_manual`): the first on what the current
    head gets most wrong in view, the second on traversable ground it gets right; each label is
    charged the paper's 3.3 s."""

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
        if request.manual and request.gt_map_a is not None and request.gt_map_b is not None:
            xa, ya, xb, yb = self._pick_manual(request, rng)
            gt_a, gt_b = float(request.gt_map_a[ya, xa]), float(request.gt_map_b[yb, xb])
        if gt_a is None or gt_b is None:
            raise UserError("the oracle annotator needs ground-truth traversability; these frames have none "
                            "(use a world, or --annotator terminal|replay)")
        t = relation_from_values(float(gt_a), float(gt_b), self.tolerance)
        if self.label_noise > 0 and rng.random() < self.label_noise:
            t = int(rng.choice([v for v in (-1, 0, 1) if v != t]))
        return request.label(t, xa, ya, xb, yb)

    MANUAL_TOP = 0.01          # the first pixel: one of the worst 1% of the head's errors
    MANUAL_GROUND = 0.5        # the second: ground at least this traversable ...
    MANUAL_RIGHT = 0.05        # ... among the 5% of such pixels the head is closest to

    def _pick_manual(self, req: PairRequest, rng) -> tuple[int, int, int, int]:
        """(xa, ya, xb, yb) a person would choose: a = where |prediction - truth| is largest in
        image a, b = traversable ground the head gets right in image b (40 px from a in an intra
        pair). Without a prediction, the pixels proposed."""
        if req.pred_a is None or req.pred_b is None:
            return req.xa, req.ya, req.xb, req.yb
        va = req.valid_a if req.valid_a is not None else np.ones(req.gt_map_a.shape, bool)
        vb = req.valid_b if req.valid_b is not None else np.ones(req.gt_map_b.shape, bool)
        err_a = np.abs(np.asarray(req.pred_a, float) - np.asarray(req.gt_map_a, float))
        xa, ya = _pick_ranked(err_a, va, self.MANUAL_TOP, rng, largest=True) or (req.xa, req.ya)
        err_b = np.abs(np.asarray(req.pred_b, float) - np.asarray(req.gt_map_b, float))
        cand = vb & (np.asarray(req.gt_map_b) >= self.MANUAL_GROUND)
        if req.intra:
            h, w = cand.shape
            yy, xx = np.ogrid[:h, :w]
            cand &= (xx - xa) ** 2 + (yy - ya) ** 2 >= 40 ** 2
        xb, yb = _pick_ranked(err_b, cand, self.MANUAL_RIGHT, rng, largest=False) or (req.xb, req.yb)
        return int(xa), int(ya), int(xb), int(yb)


def _pick_ranked(score: np.ndarray, mask: np.ndarray, fraction: float, rng, largest: bool):
    """A random pixel (x, y) of `mask` among the `fraction` with the largest (or smallest) score;
    None when the mask is empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    v = score[ys, xs]
    k = max(1, int(round(fraction * len(v))))
    order = np.argsort(-v if largest else v, kind="stable")[:k]
    i = int(order[int(rng.integers(len(order)))])
    return int(xs[i]), int(ys[i])


class ReplayAnnotator(ScriptedAnnotator):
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
        from .tui import check_terminal as _check
        from .tui import resolve_mode
        self.mode = resolve_mode(mode)
        self.show_image = Path(show_image) if show_image else None
        self.input = input
        self.output = output
        if check_terminal and input is None and output is None:
            _check(sys.stdin, sys.stdout)
        self.started = None

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        import time

        from .tui import run_label_app
        if self.started is None:
            self.started = time.monotonic()
        return run_label_app(list(requests), on_confirm=on_confirm, on_undo=on_undo, mode=self.mode,
                             show_image=self.show_image, input=self.input, output=self.output,
                             session_started=self.started)

    def annotate(self, request: PairRequest) -> PairLabel | None:
        out = self.annotate_image([request])
        return None if out is None else out[0]


def load_annotator(spec: str, seed: int = 0) -> Annotator:
    """A user's annotator from "package.module:ClassName": the class is made with `seed=` when its
    constructor takes one, else with no arguments. A class with only `annotate` gets the scripted
    annotators' `annotate_image`. Anything wrong is one UserError line."""
    import importlib
    import inspect

    mod_name, _, cls_name = spec.partition(":")
    if not mod_name or not cls_name:
        raise UserError(f"annotator {spec!r}: expected terminal, oracle, replay or package.module:ClassName")
    try:
        try:
            module = importlib.import_module(mod_name)
        except ModuleNotFoundError as exc:
            if exc.name != mod_name.split(".")[0] or os.getcwd() in sys.path:
                raise
            sys.path.insert(0, os.getcwd())          # a module in the current folder, as `python -m` finds it
            module = importlib.import_module(mod_name)
    except Exception as exc:  # noqa: BLE001 - any import failure is the user's module
        raise UserError(f"annotator {spec}: cannot import {mod_name} ({type(exc).__name__}: {exc})") from None
    cls = getattr(module, cls_name, None)
    if cls is None or not callable(cls):
        raise UserError(f"annotator {spec}: {mod_name} has no class {cls_name}")
    try:
        params = inspect.signature(cls).parameters
        obj = cls(seed=seed) if "seed" in params else cls()
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"annotator {spec}: {cls_name}() failed ({type(exc).__name__}: {exc})") from None
    if not callable(getattr(obj, "annotate_image", None)):
        if not callable(getattr(obj, "annotate", None)):
            raise UserError(f"annotator {spec}: {cls_name} has neither annotate(request) nor annotate_image(requests)")
        return _Wrapped(obj, cls_name)
    if not hasattr(obj, "cost_per_label"):
        obj.cost_per_label = HUMAN_COST_S
    return obj


class _Wrapped(ScriptedAnnotator):
    """A user's object with only `annotate(request)`, as a scripted annotator."""

    def __init__(self, obj, name: str):
        self.obj, self.name = obj, name
        self.cost_per_label = getattr(obj, "cost_per_label", HUMAN_COST_S)

    def annotate(self, request: PairRequest):
        return self.obj.annotate(request)


def make_annotator(name: str, *, label_noise: float = 0.0, seed: int = 0, replay_file=None,
                   mode: str = "auto", show_image=None) -> Annotator:
    if ":" in name:
        return load_annotator(name, seed)
    if name == "oracle":
        return OracleAnnotator(label_noise=label_noise, seed=seed)
    if name == "replay":
        if not replay_file:
            raise UserError("--annotator replay needs --replay-file FILE (a session's labels.jsonl or a pair-label CSV)")
        return ReplayAnnotator(replay_file)
    if name == "terminal":
        return TerminalAnnotator(mode=mode, show_image=show_image)
    raise UserError(f"unknown annotator {name!r}; choose one of {', '.join(ANNOTATORS)} or package.module:ClassName")

