"""The human-in-the-loop learner (DESIGN.md sections 3-4; paper Sec. III-B, III-C).

    learner = HilLearner(model, OracleAnnotator(seed=0), HilConfig(alpha=1.0), store=None)
    for frame_id, frame in frames:
        res = learner.observe_frame(frame_id, frame)      # or observe(frame_id, rgb, gt=, sky=, segments=)
        if res.asked:      # the robot was stopped for res.pause_s seconds of episode time
            ...
        trav = res.prediction.traversability

Per frame: the class token is checked against the novelty index (tau = mu + alpha * sigma). If the
frame is novel the learner *pauses* (``paused`` is True and ``on_pause`` is called: the caller
commands zero twist; nothing else moves the robot), asks the annotator for the intra-image pair
and, once any image is labelled, a cross-image pair against a random labelled image, retrains the
head from scratch on every label, recomputes the threshold, then resumes (``on_resume``).

Time accounting per pause: ``annotation_s`` (charged to the episode clock: the measured wall time
for a person, the paper's 1.5 s / 3.3 s per label for scripted annotators), ``annotation_wall_s``
(what it really took here) and ``retrain_s`` (measured), kept separately in ``pauses``.

Determinism / resume: every random draw of a novel image comes from a stream named after the
image (``SeedTree(seed).generator("hil/select/<image>")``), so the same frames with the same seed
ask the same pairs, and a session resumed from its store (``restore()``) continues bit for bit:
labels already in the store for an image are not asked again, the head is retrained on the
same labels in the same order.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import UserError
from ..labels import EQUAL_TOLERANCE, PairLabel, relation_from_values
from ..perception.visibility import frame_visible
from ..seeding import SeedTree
from ..sim.pixels import pixel_heights
from .annotators import PairRequest
from .selection import (UNFAMILIAR_BELOW, UNFAMILIAR_VOUCHED, SelectionConfig, segment_map, select_blocked,
                        select_cross, select_intra, select_target, select_unfamiliar, snap_pixel,
                        unfamiliar_blob, valid_mask)
from .terrain import MEMORY as TERRAIN_MEMORY
from .terrain import patch_features, terrain_change


MIN_NEAR_PIXELS = 2000           # fewer near pixels than this: the far ones stay pickable


@dataclass(frozen=True)
class HilConfig:
    alpha: float = 1.0            # novelty threshold tau = mu + alpha * sigma (paper: 1, 2, 3)
    selection: str = "smart"      # random | smart | smart-both | manual
    metric: str = "l2"            # novelty index metric: l2 | cosine
    margin: int = 16              # [px] never pick pixels closer to the border
    min_distance: float = 40.0    # [px] minimum distance of an intra pair's pixels
    max_label_depth: float | None = 6.0   # [m] simulator frames: pixels farther than this (beyond
                                  # the map's traversability range) are not picked - a label on
                                  # the far background never reaches the map; None: any depth
    min_snr: float = 0.0          # simulator frames: pixels whose brightness is under this many of
                                  # the camera's noise std (perception/visibility.py) are not picked
                                  # - nobody can say what a black pixel is; 0: any pixel
    ask_unfamiliar: bool = False  # also ask when a near blob the head has not been taught about
                                  # (selection.unfamiliar_blob) is in view, however familiar the
                                  # image as a whole (not a paper trigger; opt-in)
    unfamiliar_interval: int = 10  # frames between two unfamiliar asks
    unfamiliar_raised: float | None = None   # [m] simulator frames: the unfamiliar trigger counts
                                  # only pixels whose 3-D point (depth) stands at least this far
                                  # above the ground (z = 0): a rock, a log, a block - not a lit
                                  # patch of asphalt; the map's values still come from the head
                                  # alone (not a paper trigger; opt-in); None: every pixel
    aim_unfamiliar: bool = False  # a novel ask's intra pair goes on the near blob the head has not
                                  # been taught about (selection.unfamiliar_blob) when there is one,
                                  # instead of a random pixel (not the paper's; opt-in: on the lot it did worse)
    ask_terrain: bool = False     # also ask when the route ahead (observe's `route`) crosses ground
                                  # unlike the ground the robot drives onto and the head calls it
                                  # ground (hil/terrain.py; not a paper trigger; opt-in)
    terrain_interval: int = 20    # frames between two terrain asks (6 s at the episode's 3.3 Hz)
    second_gap: int = 1           # frames looked at from the first image to the second. While the
                                  # index has one image every frame is novel (DESIGN.md section 3);
                                  # 1 asks the very next frame, 0.3 s later in an episode, a view
                                  # ~0.1 m and ~15 deg on whose distance to the first becomes the
                                  # first threshold - the count then hangs on that pair
                                  # (docs/RESULTS_NAV.md). 3 (0.9 s later) asks fewer
                                  # images but more night runs fail, so 1 stays the default
    seed: int = 0

    def __post_init__(self):
        if not (isinstance(self.alpha, (int, float)) and math.isfinite(self.alpha) and self.alpha >= 0):
            raise UserError(f"--alpha must be a finite number >= 0, got {self.alpha!r}")
        if self.metric not in ("l2", "cosine"):
            raise UserError(f"novelty metric must be l2 or cosine, got {self.metric!r}")
        if not (isinstance(self.second_gap, int) and self.second_gap >= 1):
            raise UserError(f"second_gap must be an integer >= 1 (frames), got {self.second_gap!r}")
        if not (isinstance(self.terrain_interval, int) and self.terrain_interval >= 1):
            raise UserError(f"terrain_interval must be an integer >= 1, got {self.terrain_interval!r}")
        if self.unfamiliar_raised is not None and not self.unfamiliar_raised > 0:
            raise UserError(f"unfamiliar_raised must be a positive height [m] or None, got {self.unfamiliar_raised!r}")
        if not self.min_snr >= 0:
            raise UserError(f"min_snr must be >= 0, got {self.min_snr!r}")
        if self.max_label_depth is not None and not self.max_label_depth > 0:
            raise UserError(f"max label depth must be positive, got {self.max_label_depth!r}")
        SelectionConfig(self.selection, self.margin, self.min_distance)   # validates


@dataclass
class PauseRecord:
    frame_id: str
    n_labels: int
    annotation_s: float        # charged to the episode clock
    annotation_wall_s: float   # measured here
    retrain_s: float           # measured head retrain (from scratch)
    distance: float
    threshold: float


@dataclass
class ObserveResult:
    frame_id: str
    asked: bool                          # the robot stopped and labels were asked
    novel: bool
    distance: float                      # nearest-neighbour distance of the class token
    threshold: float                     # novelty threshold before this frame (inf: < 2 images)
    labels: list[PairLabel] = field(default_factory=list)
    annotation_s: float = 0.0            # charged human time (scripted: 1.5 s / 3.3 s per label)
    annotation_wall_s: float = 0.0
    retrain_s: float = 0.0
    prediction: object = None            # perception Prediction for this frame (after retraining)
    quit: bool = False                   # the annotator quit (labels so far are saved)
    reason: str | None = None            # why it asked: "novel" | "blocked" | "unfamiliar" | "reroute" |
                                         #     "step" | "terrain" | "slip" (None: not asked)
    route_index: int | None = None       # "terrain": the index of the route point asked about

    @property
    def pause_s(self) -> float:
        """Episode time the robot stands still for this frame."""
        return self.annotation_s + self.retrain_s


def image_id_for(frame_id) -> str:
    if isinstance(frame_id, (int, np.integer)):
        return f"{int(frame_id):06d}"
    s = str(frame_id)
    if not s or any(c in s for c in "/\\\0") or s.startswith("."):
        raise UserError(f"frame id {frame_id!r} cannot name an image file")
    return s


@dataclass
class _Known:
    """A labelled image kept for cross pairs."""
    rgb: np.ndarray
    valid: np.ndarray
    gt: np.ndarray | None
    feats: object


class HilLearner:
    def __init__(self, model, annotator, config: HilConfig = HilConfig(), store=None,
                 on_pause: Callable[[str], None] | None = None,
                 on_resume: Callable[[str], None] | None = None, log: Callable[[str], None] | None = None):
        from ..perception.model import FeatureCache
        from ..perception.novelty import NoveltyIndex
        self.model = model
        self.annotator = annotator
        self.config = config
        self.store = store
        self.on_pause = on_pause
        self.on_resume = on_resume
        self.log = log or (lambda msg: None)
        self.rngs = SeedTree(config.seed)
        self.cache = FeatureCache()
        self.index = NoveltyIndex(metric=config.metric)
        self.known: dict[str, _Known] = {}          # labelled images, in labelling order
        self.labels: list[PairLabel] = []
        self.pauses: list[PauseRecord] = []
        self.paused = False
        self.frames_seen = 0
        self.retrain_count = 0
        self._last_unfamiliar = -10 ** 9            # frames_seen at the last unfamiliar ask
        self._last_terrain = -10 ** 9               # ... and at the last terrain ask
        self._first_image_frame = -10 ** 9          # frames_seen when the first image was labelled
        self._terrain_memory = None                 # features of terrain asks answered "equal" (hil/terrain.py)

    # -- state --------------------------------------------------------------------------------
    @property
    def threshold(self) -> float:
        return float(self.index.threshold(self.config.alpha))

    @property
    def labelled_images(self) -> list[str]:
        return list(self.known)

    def totals(self) -> dict:
        return {"frames": self.frames_seen, "images_labelled": len(self.known), "labels": len(self.labels),
                "annotation_s": sum(p.annotation_s for p in self.pauses),
                "annotation_wall_s": sum(p.annotation_wall_s for p in self.pauses),
                "retrain_s": sum(p.retrain_s for p in self.pauses), "pauses": len(self.pauses)}

    def _is_novel(self, token) -> tuple[bool, float, float]:
        thr = self.threshold
        if len(self.known) < 2 or not math.isfinite(thr):
            d = float(self.index.distance(token)) if len(self.known) >= 1 else math.inf
            early = len(self.known) == 1 and self.frames_seen - self._first_image_frame < self.config.second_gap
            return not early, d, thr
        d = float(self.index.distance(token))
        return d >= thr, d, thr

    # -- main entry ---------------------------------------------------------------------------
    def observe_frame(self, frame_id, frame, feats=None, force: str | None = None,
                      visible: np.ndarray | None = None, target=None, route=None) -> ObserveResult:
        """Convenience for simulator CameraFrames (rgb, traversability, sky, depth, segmentation,
        class_ids). Pixels beyond `max_label_depth` join the sky as never picked (they are stored
        with it, so a resumed session picks the same pixels), unless that leaves fewer than
        MIN_NEAR_PIXELS to choose from (facing open space) or only one region (at night on an
        empty lot: an intra pair of two asphalt pixels says nothing about what to avoid). With
        `min_snr`, pixels too dark to show anything (perception/visibility.py) join them;
        the first of sky + far + dark, sky + far, sky that leaves enough to pick from is used
        (`visible`: the caller's visibility mask of this frame, saves computing it again).
        `force="blocked"` / `"reroute"`: ask even if the frame is not novel (see `observe`)."""
        sky = getattr(frame, "sky", None)
        depth = getattr(frame, "depth", None)
        segments = segment_map(getattr(frame, "segmentation", None), getattr(frame, "class_ids", None))
        md = self.config.max_label_depth
        if sky is not None:
            # never picked, most restrictive first: sky + far + too dark, sky + far, sky
            far = ~(np.asarray(depth) <= md) if depth is not None and md is not None else None
            dark = None
            if self.config.min_snr > 0:
                dark = ~(visible if visible is not None else frame_visible(frame, self.config.min_snr))
                dark = dark if dark.any() else None
            sky = np.asarray(sky, bool)
            options = []
            if dark is not None:
                options.append(sky | dark | far if far is not None else sky | dark)
            if far is not None:
                options.append(sky | far)
            for unlabelable in options:
                near = valid_mask(unlabelable.shape, unlabelable, self.config.margin)
                if near.sum() >= MIN_NEAR_PIXELS and (segments is None or np.unique(segments[near]).size >= 2):
                    sky = unlabelable
                    break
        raised = None
        if (self.config.ask_unfamiliar and self.config.unfamiliar_raised is not None and depth is not None
                and getattr(frame, "K", None) is not None and getattr(frame, "T_world_cam", None) is not None):
            raised = pixel_heights(np.asarray(depth), frame.K, frame.T_world_cam) >= self.config.unfamiliar_raised
        return self.observe(frame_id, frame.rgb, gt=getattr(frame, "traversability", None),
                            sky=sky, segments=segments, feats=feats, depth=depth, force=force, target=target,
                            raised=raised, route=route)

    def observe(self, frame_id, rgb: np.ndarray, gt: np.ndarray | None = None, sky: np.ndarray | None = None,
                segments: np.ndarray | None = None, feats=None, depth: np.ndarray | None = None,
                force: str | None = None, target=None, raised: np.ndarray | None = None,
                route=None) -> ObserveResult:
        """One camera frame. gt: ground-truth traversability (oracle only); sky: (H, W) bool, never
        picked; segments: region ids (selection avoids two pixels of one region); feats: the
        model's ImageFeatures of `rgb` when the caller already has them (saves a backbone pass);
        depth: metres per pixel (blocked asks prefer near pixels).

        force="blocked": the navigation found no plan that avoids the map's obstacles; ask about
        this frame even if it is not novel (an image already labelled is not asked again), with
        the intra pair on a near blocker vs a near free pixel (`selection.select_blocked`).
        force="reroute" with `target` (x, y): the pixel of what just closed the robot's way
        (nav/reroute.py) is one end of the intra pair (`selection.select_target`).
        force="step" with `target`: the pixel of a step on the route ahead that the map calls
        passable (nav/stepask.py); asked as "reroute" is, but only when the head cannot vouch for
        that pixel (`vouches_for`): else nothing is asked. force="slip" with `target`: the pixel
        of the ground the robot is losing traction on (nav/slip.py; in a frame from before it got
        there), or (xa, ya, xb, yb) with the pixel of the ground it gripped before as the second:
        the intra pair (snapped to valid pixels; else as "reroute" is), novel or not. raised: (H, W) bool, the pixels that
        stand up from the ground (`unfamiliar_raised`); the unfamiliar trigger looks only at them.
        route: ((N, 2) pixels, (N,) metres along) of the controller's route ahead in this image
        (NaN: not in view), for the terrain trigger (`ask_terrain`, hil/terrain.py)."""
        if force not in (None, "blocked", "unfamiliar", "reroute", "step", "slip"):
            raise ValueError(f"unknown ask reason {force!r}")
        image = image_id_for(frame_id)
        self.frames_seen += 1
        if feats is None:
            feats = self.model.features(rgb)
        pred = self._predict(rgb, feats)
        novel, dist, thr = self._is_novel(pred.class_token)
        unfamiliar = None               # (blob mask, familiarity map) when the unfamiliar trigger fires
        if (not novel and force is None and self.config.ask_unfamiliar and self.known
                and self.frames_seen - self._last_unfamiliar >= self.config.unfamiliar_interval):
            valid = valid_mask(rgb.shape[:2], sky, self.config.margin)
            unfamiliar = self._unfamiliar(pred, valid if raised is None else valid & raised, depth)
            if unfamiliar is not None:
                force = "unfamiliar"
                self._last_unfamiliar = self.frames_seen
        if force == "step" and (target is None or self.vouches_for(pred, target)):
            force = None
        terrain = None                  # (route index, intra pair) when the terrain trigger fires
        if (not novel and force is None and self.config.ask_terrain and route is not None and self.known
                and self.frames_seen - self._last_terrain >= self.config.terrain_interval):
            valid = valid_mask(rgb.shape[:2], sky, self.config.margin)
            terrain = terrain_change(lambda pts: self.model.features_at(feats, pts), route[0], route[1], valid,
                                     self._calibrated(pred), memory=self._terrain_memory)
            if terrain is not None:
                force = "terrain"
                self._last_terrain = self.frames_seen
        if image in self.known:
            novel = force = False   # a frame id seen again (resume): already labelled
        if not (novel or force):
            return ObserveResult(image, False, False, dist, thr, prediction=pred)
        # a step the head cannot vouch for, or ground the robot slipped on, is what this frame
        # must teach, novel or not
        reason = force if force in ("step", "slip") else "novel" if novel else force

        self.paused = True
        if self.on_pause:
            self.on_pause(image)
        try:
            res = self._ask(image, rgb, feats, pred, gt, sky, segments, dist, thr, depth, reason, novel, unfamiliar,
                            terrain[1] if reason == "terrain" else target)
            if reason == "terrain":
                res.route_index = terrain[0]
                if res.labels and res.labels[0].t == 0:
                    self._remember_terrain(feats, terrain[1][:2], valid)
            return res
        finally:
            self.paused = False
            if self.on_resume:
                self.on_resume(image)

    def _remember_terrain(self, feats, pixel, valid) -> None:
        """A terrain ask answered "equal": the asked patch's features count as the ground from now on."""
        f = patch_features(lambda pts: self.model.features_at(feats, pts), pixel, valid)
        if f.size:
            m = f if self._terrain_memory is None else np.concatenate([self._terrain_memory, f])
            self._terrain_memory = m[-TERRAIN_MEMORY:]

    def _familiarity(self, pred):
        """The head's per-pixel familiarity of `pred` (model.familiarity), or None (a model without
        one, or an untrained head)."""
        fam_fn = getattr(self.model, "familiarity", None)
        return None if fam_fn is None else fam_fn(np.asarray(pred.novelty))

    def _calibrated(self, pred) -> np.ndarray:
        """The head's calibrated traversability of `pred` (its raw output without a calibration)."""
        cal = getattr(self.model, "calibrated", None)
        return cal(pred.traversability) if cal is not None else np.asarray(pred.traversability)

    def _unfamiliar(self, pred, valid, depth):
        """(blob, familiarity map) of the near unfamiliar blob among the `valid` pixels
        (selection.unfamiliar_blob), or None."""
        if getattr(self.model, "familiarity", None) is None:
            return None
        fam = self._familiarity(pred)
        blob = unfamiliar_blob(fam, self._calibrated(pred), valid, depth)
        return None if blob is None else (blob, fam)

    def vouches_for(self, pred, pixel) -> bool:
        """Whether the head can vouch for what it predicts at `pixel` (x, y): it was taught about
        something like it (familiarity at least UNFAMILIAR_BELOW), or it calls it no better than
        UNFAMILIAR_VOUCHED (calibrated) - it does not claim ground there. Without a familiarity
        (an untrained head) it cannot."""
        fam = self._familiarity(pred)
        if fam is None:
            return False
        h, w = fam.shape
        x = int(np.clip(round(float(pixel[0])), 0, w - 1))
        y = int(np.clip(round(float(pixel[1])), 0, h - 1))
        if float(fam[y, x]) >= UNFAMILIAR_BELOW:
            return True
        return float(self._calibrated(pred)[y, x]) <= UNFAMILIAR_VOUCHED

    def predict(self, rgb: np.ndarray):
        """The current head's Prediction of an image (nothing is asked or counted)."""
        return self._predict(rgb, self.model.features(rgb))

    def _predict(self, rgb, feats):
        fn = getattr(self.model, "predict_features", None)
        if fn is not None:
            return fn(feats)
        return self.model.predict(rgb)

    def _requests(self, image, rgb, pred, gt, valid, segments, depth=None, reason="novel",
                  unfamiliar=None, target=None) -> list[PairRequest]:
        cfg = self.config
        rng = self.rngs.generator(f"hil/select/{image}")
        novelty = np.asarray(pred.novelty)
        trav = np.asarray(pred.traversability)
        pair = None

        def nav_map():                              # what the map fuses (the raw head without it)
            nav = getattr(self.model, "navigation_traversability", None)
            return nav(pred) if nav is not None else trav

        if reason == "blocked":
            pair = select_blocked(rng, valid, nav_map(), depth, cfg.min_distance)
        elif reason == "unfamiliar" and unfamiliar is not None:
            pair = select_unfamiliar(rng, valid, *unfamiliar, depth, cfg.min_distance)
        elif reason == "terrain" and target is not None:
            pair = tuple(target)                    # the new terrain vs the ground right ahead
        elif reason == "slip" and target is not None and len(target) == 4:
            # the ground the wheels slipped on vs the ground they gripped just before (nav/slip.py)
            a, b = snap_pixel(valid, target[:2]), snap_pixel(valid, target[2:])
            pair = (*a, *b) if a is not None and b is not None and a != b else None
            target = target[:2]                     # else: as a re-route ask about the slip pixel
        if pair is None and reason in ("reroute", "step", "slip") and target is not None:
            pair = select_target(rng, valid, nav_map(), target, depth, cfg.min_distance)
        shown = reason if pair is not None else "novel"     # what the UI says about the intra pair
        if pair is None and cfg.aim_unfamiliar and self.known:
            blob = self._unfamiliar(pred, valid, depth)
            if blob is not None:
                pair = select_unfamiliar(rng, valid, *blob, depth, cfg.min_distance)
        if pair is None:
            pair = select_intra(cfg.selection, rng, valid, novelty=novelty, segments=segments,
                                min_distance=cfg.min_distance)
        xa, ya, xb, yb = pair
        total = 2 if self.known else 1
        g = (lambda m, x, y: None if m is None else float(m[y, x]))
        reqs = [PairRequest(image, rgb, xa, ya, image, rgb, xb, yb,
                            predicted_t=relation_from_values(float(trav[ya, xa]), float(trav[yb, xb]), EQUAL_TOLERANCE),
                            index=0, total=total, strategy=cfg.selection, gt_a=g(gt, xa, ya), gt_b=g(gt, xb, yb),
                            pred_a=trav, pred_b=trav, valid_a=valid, valid_b=valid, gt_map_a=gt, gt_map_b=gt,
                            frame_id=image, reason=shown)]
        if self.known:
            names = list(self.known)
            old = names[int(rng.integers(len(names)))]
            k = self.known[old]
            old_pred = self._predict(k.rgb, k.feats)
            xn, yn, xo, yo = select_cross(cfg.selection, rng, valid, k.valid, novelty_new=novelty,
                                          novelty_old=np.asarray(old_pred.novelty))
            otrav = np.asarray(old_pred.traversability)
            reqs.append(PairRequest(image, rgb, xn, yn, old, k.rgb, xo, yo,
                                    predicted_t=relation_from_values(float(trav[yn, xn]), float(otrav[yo, xo]),
                                                                     EQUAL_TOLERANCE),
                                    index=1, total=total, strategy=cfg.selection, gt_a=g(gt, xn, yn),
                                    gt_b=g(k.gt, xo, yo), pred_a=trav, pred_b=otrav, valid_a=valid,
                                    valid_b=k.valid, gt_map_a=gt, gt_map_b=k.gt, frame_id=image))
        return reqs

    def _ask(self, image, rgb, feats, pred, gt, sky, segments, dist, thr, depth=None, reason="novel",
             novel=True, unfamiliar=None, target=None) -> ObserveResult:
        cfg = self.config
        valid = valid_mask(rgb.shape[:2], sky, cfg.margin)
        if not valid.any():
            self.log(f"frame {image}: nothing to label (all sky or border); not asked")
            return ObserveResult(image, False, novel, dist, thr, prediction=pred)
        if self.store is not None:
            self.store.save_image(image, rgb, sky=sky, gt=gt)
        reqs = self._requests(image, rgb, pred, gt, valid, segments, depth, reason, unfamiliar, target)

        # pairs of this image already confirmed (a resumed session) are not asked again
        have: dict[int, PairLabel] = {}
        if self.store is not None:
            for rec in self.store.state.labels_of(image):
                have[rec.pair] = rec.label
        pending = [r for r in reqs if r.index not in have]

        charged = 0.0

        def on_confirm(req: PairRequest, label: PairLabel, seconds: float) -> None:
            nonlocal charged
            charged += seconds
            if self.store is not None:
                self.store.append_label(image, image, req.index, label, cfg.selection, seconds)

        def on_undo(req: PairRequest, label: PairLabel) -> None:
            nonlocal charged
            if self.store is not None:
                self.store.undo_last(image)

        t0 = time.perf_counter()
        answers = self.annotator.annotate_image(pending, on_confirm=on_confirm, on_undo=on_undo) if pending else []
        wall = time.perf_counter() - t0
        cost = getattr(self.annotator, "cost_per_label", None)
        annotation_s = wall if cost is None else charged
        if answers is None:
            self.pauses.append(PauseRecord(image, 0, annotation_s, wall, 0.0, dist, thr))
            return ObserveResult(image, True, novel, dist, thr, annotation_s=annotation_s, annotation_wall_s=wall,
                                 prediction=pred, quit=True, reason=reason)
        for req, lab in zip(pending, answers):
            have[req.index] = lab
        labels = [have[i] for i in sorted(have)]

        # add the image and its labels to the training set, retrain from scratch
        self._add_labelled(image, rgb, valid, gt, feats, pred.class_token, labels)
        if self.store is not None:
            self.store.mark_done(image, image)
        self.log(f"frame {image}: retraining the head on {len(self.labels)} label(s)...")
        t1 = time.perf_counter()
        self._retrain()
        retrain_s = time.perf_counter() - t1
        if self.store is not None:
            self.store.save_head(self.model, self.labels)
            self.store.save_cache(self.cache)
        new_thr = self.threshold
        self.log(f"frame {image}: {len(labels)} label(s), annotation {annotation_s:.2f} s, retrain {retrain_s:.3f} s, "
                 f"threshold {new_thr:.4g}")
        self.pauses.append(PauseRecord(image, len(labels), annotation_s, wall, retrain_s, dist, thr))
        pred_after = self._predict(rgb, feats)
        return ObserveResult(image, True, novel, dist, thr, labels, annotation_s, wall, retrain_s, pred_after,
                             reason=reason)

    def _add_labelled(self, image, rgb, valid, gt, feats, token, labels: list[PairLabel]) -> None:
        self.cache.add_image(image, np.asarray(token, dtype=np.float32))
        self.known[image] = _Known(rgb, valid, gt, feats)
        if len(self.known) == 1:
            self._first_image_frame = self.frames_seen
        for lab in labels:
            fa = self.known[lab.image_a].feats
            fb = self.known[lab.image_b].feats
            feat_a = self.model.features_at(fa, np.array([[lab.xa, lab.ya]]))[0]
            feat_b = self.model.features_at(fb, np.array([[lab.xb, lab.yb]]))[0]
            self.cache.add_label(lab, feat_a, feat_b)
            self.labels.append(lab)
        self.index.add(np.asarray(token, dtype=np.float32)[None, :])

    def _retrain(self) -> None:
        """Retrain the head from scratch on the whole cache, on one thread: the problem is tiny
        (a few hundred 384-D rows), and on a busy machine OpenMP's worker threads made the same
        retrain 10-30x slower (0.6 s vs 6-22 s measured on 2 shared cores)."""
        from ..perception.head import torch_threads
        with torch_threads(1):
            self.model.retrain(self.cache)
        self.retrain_count += 1

    # -- resume -------------------------------------------------------------------------------
    def restore(self) -> int:
        """Rebuild the learner from its store (labels, images); returns the number of images.

        The head is retrained from scratch on the stored labels in their order (bit-identical to
        the head the interrupted run had after its last completed image); when the store's head
        was trained on the same labels it is checked against the retrained one."""
        if self.store is None:
            return 0
        st = self.store.state
        for image, _frame in st.done:
            rgb, sky, gt = self.store.load_image(image)
            feats = self.model.features(rgb)
            valid = valid_mask(rgb.shape[:2], sky, self.config.margin)
            labels = [r.label for r in st.labels_of(image)]
            self._add_labelled(image, rgb, valid, gt, feats, self._predict(rgb, feats).class_token, labels)
        if self.known:
            self._retrain()
            self.store.save_head(self.model, self.labels)
            self.store.save_cache(self.cache)
        return len(self.known)

    def resume_frame(self) -> int | None:
        """Index of the first frame to process on resume (after the last fully labelled one),
        when frame ids are integers; None for a fresh store."""
        if self.store is None or not self.store.state.done:
            return None
        last = self.store.state.done[-1][1]
        try:
            return int(last) + 1
        except ValueError:
            return None
