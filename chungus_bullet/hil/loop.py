"""The human-in-the-loop learner (paper Sec. III-B, III-C; docs/ARCHITECTURE.md, "Asks").

    learner = HilLearner(model, OracleAnnotator(seed=0), HilConfig(alpha=1.0), store=None)
    for frame_id, frame in frames:
        a = learner.assess_frame(frame_id, frame)     # predict + decide; nothing asked yet
        if a.reason is not None:                      # stop the robot here, then
            res = learner.ask(a)                      # label, retrain, predict again
        # or both in one: res = learner.observe_frame(frame_id, frame)

Per frame: the class token is checked against the novelty index (tau = mu + alpha * sigma). If the
frame is novel (or a trigger's AskRequest or the unfamiliar trigger says so, hil/asks.py) the
caller stops the robot (``observe`` calls ``on_pause`` for it), and ``ask`` asks the annotator for the intra-image pair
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
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..errors import UserError
from ..labels import EQUAL_TOLERANCE, PairLabel, relation_from_values
from ..perception.visibility import frame_visible
from ..seeding import SeedTree
from ..sim.pixels import pixel_heights
from .annotators import SKIP, AnnotatorError, PairRequest, as_answer
from .asks import AskRequest, Reason, counted
from .config import UNFAMILIAR_RAISED, HilConfig
from .records import Assessment, ObserveResult, PauseRecord, image_id_for  # noqa: F401 (re-exported)
from .selection import (
    UNFAMILIAR_NEAR,
    segment_map,
    select_cross,
    select_intra,
    select_target,
    select_unfamiliar,
    unfamiliar_blob,
    valid_mask,
)

MIN_NEAR_PIXELS = 2000           # fewer near pixels than this: the far ones stay pickable


@dataclass
class _Known:
    """A labelled image kept for cross pairs."""
    rgb: np.ndarray
    valid: np.ndarray
    gt: np.ndarray | None
    feats: object
    depth: np.ndarray | None = None


class HilLearner:
    def __init__(self, model, annotator, config: HilConfig = HilConfig(), store=None,
                 on_pause: Callable[[str], None] | None = None,
                 on_resume: Callable[[str], None] | None = None, log: Callable[[str], None] | None = None):
        from ..perception.cache import FeatureCache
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
        self.partial_labels = 0                     # labels confirmed on an image whose ask was quit
        self._last_unfamiliar = -10 ** 9            # frames_seen at the last unfamiliar ask
        self._first_image_frame = -10 ** 9          # frames_seen when the first image was labelled
        # where the caller knows it, an image's place in its source ("3 of 12" in a folder) for the prompt
        self.position: Callable[[str], str | None] | None = None

    # -- state --------------------------------------------------------------------------------
    @property
    def threshold(self) -> float:
        return float(self.index.threshold(self.config.alpha))

    @property
    def labelled_images(self) -> list[str]:
        return list(self.known)

    def totals(self) -> dict:
        # an image the annotator quit on with some of its pairs confirmed counts as labelled
        return {"frames": self.frames_seen, "images_labelled": len(self.known) + (self.partial_labels > 0),
                "labels": len(self.labels) + self.partial_labels,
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
    def observe_frame(self, frame_id, frame, feats=None, request: AskRequest | None = None,
                      visible: np.ndarray | None = None, target=None) -> ObserveResult:
        """`assess_frame`, then (if it says so) `on_pause` and `ask`: one simulator frame end to end."""
        return self._observe(self.assess_frame(frame_id, frame, feats, request, visible, target))

    def observe(self, frame_id, rgb: np.ndarray, gt: np.ndarray | None = None, sky: np.ndarray | None = None,
                segments: np.ndarray | None = None, feats=None, depth: np.ndarray | None = None,
                request: AskRequest | None = None, target=None, raised: np.ndarray | None = None) -> ObserveResult:
        """`assess`, then (if it says so) `on_pause` and `ask`: one image end to end."""
        return self._observe(self.assess(frame_id, rgb, gt, sky, segments, feats, depth, request, target, raised))

    def _observe(self, a: Assessment) -> ObserveResult:
        if a.reason is None:
            return a.result()
        self.paused = True
        if self.on_pause:
            self.on_pause(a.image)
        try:
            return self.ask(a)
        finally:
            self.paused = False
            if self.on_resume:
                self.on_resume(a.image)

    def assess_frame(self, frame_id, frame, feats=None, request: AskRequest | None = None,
                     visible: np.ndarray | None = None, target=None) -> Assessment:
        """`assess` for a simulator CameraFrame (rgb, traversability, sky, depth, segmentation,
        class_ids). Pixels beyond `max_label_depth` join the sky as never picked (they are stored
        with it, so a resumed session picks the same pixels), unless that leaves fewer than
        MIN_NEAR_PIXELS to choose from (facing open space) or only one region (at night on an
        empty lot: an intra pair of two asphalt pixels says nothing about what to avoid). With
        `min_snr`, pixels too dark to show anything (perception/visibility.py) join them;
        the first of sky + far + dark, sky + far, sky that leaves enough to pick from is used
        (`visible`: the caller's visibility mask of this frame, saves computing it again)."""
        sky, depth = frame.sky, frame.depth
        segments = segment_map(frame.segmentation, frame.class_ids)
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
        if (self.config.triggers.unfamiliar == "raised" and depth is not None
                and frame.K is not None and frame.T_world_cam is not None):
            raised = pixel_heights(np.asarray(depth), frame.K, frame.T_world_cam) >= UNFAMILIAR_RAISED
        return self.assess(frame_id, frame.rgb, gt=frame.traversability, sky=sky,
                           segments=segments, feats=feats, depth=depth, request=request, target=target,
                           raised=raised, sim_time=frame.t)

    def assess(self, frame_id, rgb: np.ndarray, gt: np.ndarray | None = None, sky: np.ndarray | None = None,
               segments: np.ndarray | None = None, feats=None, depth: np.ndarray | None = None,
               request: AskRequest | None = None, target=None, raised: np.ndarray | None = None,
               sim_time: float | None = None) -> Assessment:
        """Predict one image and decide whether to ask about it; nothing is asked yet (`ask` does,
        after the caller has stopped the robot). gt: ground-truth traversability (oracle only);
        sky: (H, W) bool, never picked; segments: region ids (selection avoids two pixels of one
        region); feats: the model's ImageFeatures of `rgb` when the caller already has them (saves
        a backbone pass); depth: metres per pixel.

        The novelty trigger (paper Sec. III-C) asks when the class token is at least tau from every
        labelled image's. `request`: a trigger's AskRequest (a re-route ask) - ask about this frame
        even if it is not novel, with `target` (x, y), the pixel of what closed the robot's way
        (nav/reroute.py), as one end of the intra pair (`selection.select_target`); a novel frame
        is asked as novel. raised: (H, W) bool, the pixels that stand up from the ground; the
        unfamiliar trigger (`triggers.unfamiliar = "raised"`) looks only at them (None: it is off)."""
        if request is not None and not isinstance(request, AskRequest):
            raise ValueError(f"request must be an AskRequest, got {request!r}")
        image = image_id_for(frame_id)
        self.frames_seen += 1
        if feats is None:
            feats = self.model.features(rgb)
        pred = self._predict(rgb, feats)
        novel, dist, thr = self._is_novel(pred.class_token)
        forced = request.reason if request is not None else None
        unfamiliar = None               # (blob mask, familiarity map) when the unfamiliar trigger fires
        if (not novel and forced is None and raised is not None and self.known
                and self.frames_seen - self._last_unfamiliar >= self.config.triggers.unfamiliar_interval):
            valid = valid_mask(rgb.shape[:2], sky, self.config.margin)
            unfamiliar = self._unfamiliar(pred, valid & raised, depth)
            if unfamiliar is not None:
                forced = Reason.UNFAMILIAR
                self._last_unfamiliar = self.frames_seen
        if image in self.known:
            novel, forced = False, None   # a frame id seen again (resume): already labelled
        reason = Reason.NOVEL if novel else forced
        return Assessment(image, rgb, gt, sky, segments, feats, pred, depth, novel, dist, thr, reason,
                          target, unfamiliar, sim_time)

    def _familiarity(self, pred):
        """The head's per-pixel familiarity of `pred` (model.familiarity), or None (an untrained head)."""
        return self.model.familiarity(np.asarray(pred.novelty))

    def _calibrated(self, pred) -> np.ndarray:
        """The head's calibrated traversability of `pred` (its raw output without a calibration)."""
        return self.model.calibrated(np.asarray(pred.traversability))

    def _unfamiliar(self, pred, valid, depth):
        """(blob, familiarity map) of the near unfamiliar blob among the `valid` pixels
        (selection.unfamiliar_blob), or None."""
        if hasattr(pred, "at") and depth is not None:    # a deferred prediction: only the near valid
            near = valid & (np.asarray(depth) <= UNFAMILIAR_NEAR)   # pixels can be the blob, so it
            px = np.flatnonzero(near)                    # is evaluated there (perception/pointwise.py)
            nov, trav = np.zeros(near.shape, np.float32), np.zeros(near.shape, np.float32)
            nov.reshape(-1)[px], trav.reshape(-1)[px] = pred.at(px)[::-1]
            blob = unfamiliar_blob(self.model.familiarity(nov), self.model.calibrated(trav), near, depth)
            return None if blob is None else (blob, self._familiarity(pred))
        fam = self._familiarity(pred)
        blob = unfamiliar_blob(fam, self._calibrated(pred), valid, depth)
        return None if blob is None else (blob, fam)

    def predict(self, rgb: np.ndarray):
        """The current head's Prediction of an image (nothing is asked or counted)."""
        return self._predict(rgb, self.model.features(rgb))

    def _predict(self, rgb, feats):
        # evaluate "reads": deferred, evaluated where it is read, whole on the first whole read
        if self.model.evaluate == "reads":
            return self.model.predict_deferred(feats)
        return self.model.predict_features(feats)

    def _requests(self, image, rgb, pred, gt, valid, segments, depth=None, reason: Reason = Reason.NOVEL,
                  unfamiliar=None, target=None) -> list[PairRequest]:
        cfg = self.config
        rng = self.rngs.generator(f"hil/select/{image}")
        novelty = np.asarray(pred.novelty)
        trav = np.asarray(pred.traversability)
        pair = None
        if reason == Reason.UNFAMILIAR and unfamiliar is not None:
            pair = select_unfamiliar(rng, valid, *unfamiliar, depth, cfg.min_distance)
        elif reason == Reason.REROUTE and target is not None:
            nav = self.model.navigation_traversability(pred)                # what the map fuses
            pair = select_target(rng, valid, nav, target, depth, cfg.min_distance)
        shown = reason.value if pair is not None else Reason.NOVEL.value   # what the UI says of the intra pair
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
                            depth_a=depth, depth_b=depth, frame_id=image, reason=shown)]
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
                                    valid_b=k.valid, gt_map_a=gt, gt_map_b=k.gt, depth_a=depth, depth_b=k.depth,
                                    frame_id=image))
            reqs[1].redraw = self._redrawer(reqs[1], segments)
        reqs[0].redraw = self._redrawer(reqs[0], segments)
        return reqs

    def _redrawer(self, req: PairRequest, segments):
        """The terminal UI's `n` (both points useless): a fresh pair for `req`'s slot, anywhere among
        the pickable pixels (the random strategy: the smart ones would pick the same novel pixels
        again), from its own random stream, so a session that never redraws asks what it asked before."""
        cfg = self.config
        rng = self.rngs.generator(f"hil/redraw/{req.frame_id}/{req.index}")
        g = (lambda m, x, y: None if m is None else float(m[y, x]))

        def redraw() -> PairRequest:
            if req.intra:
                xa, ya, xb, yb = select_intra("random", rng, req.valid_a, segments=segments,
                                              min_distance=cfg.min_distance)
            else:
                xa, ya, xb, yb = select_cross("random", rng, req.valid_a, req.valid_b)
            t = relation_from_values(float(req.pred_a[ya, xa]), float(req.pred_b[yb, xb]), EQUAL_TOLERANCE)
            return replace(req, xa=int(xa), ya=int(ya), xb=int(xb), yb=int(yb), predicted_t=t,
                           gt_a=g(req.gt_map_a, xa, ya), gt_b=g(req.gt_map_b, xb, yb),
                           reason=Reason.NOVEL.value if req.intra else req.reason)
        return redraw

    def ask(self, a: Assessment) -> ObserveResult:
        """Ask the annotator about an assessed frame (`assess` said why), add its labels, retrain the
        head from scratch on every label (paper Sec. III-B) and predict the frame again. The caller
        has stopped the robot; the annotator's time is charged to the episode clock."""
        if a.reason is None:
            return a.result()
        cfg = self.config
        image, rgb, feats, pred, gt, sky = a.image, a.rgb, a.feats, a.prediction, a.gt, a.sky
        dist, thr, novel, reason = a.distance, a.threshold, a.novel, a.reason.value
        valid = valid_mask(rgb.shape[:2], sky, cfg.margin)
        if not valid.any():
            self.log(f"frame {image}: nothing to label (all sky or border); not asked")
            return ObserveResult(image, False, novel, dist, thr, prediction=pred)
        if self.store is not None:
            self.store.save_image(image, rgb, sky=sky, gt=gt)
        reqs = self._requests(image, rgb, pred, gt, valid, a.segments, a.depth, a.reason, a.unfamiliar, a.target)
        before = len(self.labels) + (len(self.store.state.labels_of(image)) if self.store is not None else 0)
        context = self._context(image, a, before)
        for r in reqs:
            r.context = context
            r.labels_before = before

        have, earlier = self._confirmed_before(image)
        pending = [r for r in reqs if r.index not in have]
        charged = 0.0
        confirmed: list[PairLabel] = []             # this image's labels confirmed in this ask

        def on_confirm(req: PairRequest, label: PairLabel, seconds: float) -> None:
            nonlocal charged
            charged += seconds
            confirmed.append(label)
            if self.store is not None:
                self.store.append_label(image, image, req.index, label, cfg.selection, seconds)

        def on_undo(req: PairRequest, label: PairLabel) -> None:
            if confirmed:
                confirmed.pop()
            if self.store is not None:
                self.store.undo_last(image)

        t0 = time.perf_counter()
        answers = self._annotate(image, pending, on_confirm, on_undo) if pending else []
        wall = time.perf_counter() - t0
        cost = getattr(self.annotator, "cost_per_label", None)
        annotation_s = (wall if cost is None else charged) + earlier
        if answers is None:
            # quit: the labels confirmed on this image are in the store (a resume asks only the rest)
            # and count as given, though the head has not learned them yet
            partial = [have[i] for i in sorted(have)] + confirmed
            self.partial_labels = len(partial)
            self.pauses.append(PauseRecord(image, len(partial), annotation_s, wall, 0.0, dist, thr))
            return ObserveResult(image, True, novel, dist, thr, labels=partial, annotation_s=annotation_s,
                                 annotation_wall_s=wall, prediction=pred, quit=True, reason=reason)
        for req, lab in zip(pending, answers):
            if lab is not SKIP:                     # "can't tell": no label for this pair
                have[req.index] = lab
        labels = [have[i] for i in sorted(have)]

        # add the image and its labels to the training set, retrain from scratch
        self._add_labelled(image, rgb, valid, gt, feats, pred.class_token, labels, a.depth)
        if self.store is not None and image not in self.store.done_images():   # (asked again on a resume)
            self.store.mark_done(image, image)
        self.log(f"frame {image}: retraining the head on {len(self.labels)} label(s)...")
        t1 = time.perf_counter()
        if self.labels:                             # (every answer so far "can't tell": nothing to learn)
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

    def _confirmed_before(self, image: str) -> tuple[dict[int, PairLabel], float]:
        """The pairs of `image` already confirmed (a resumed session: not asked again), by pair
        index, and the annotation time they were charged then."""
        have: dict[int, PairLabel] = {}
        earlier = 0.0
        if self.store is not None:
            for rec in self.store.state.labels_of(image):
                have[rec.pair] = rec.label
                earlier += rec.annotation_s
        return have, earlier

    def _context(self, image: str, a: Assessment, n_labels: int) -> str:
        """What the prompt says about this ask: which image, the labels so far (this image's
        confirmed ones included; the terminal UI counts on as pairs are confirmed), the sim time, why."""
        where = self.position(image) if self.position is not None else None
        parts = [f"image {where or len(self.known) + 1} ({image})", f"{counted(n_labels, 'label')} so far"]
        if a.sim_time is not None:
            parts.append(f"sim time {a.sim_time:.1f} s")
        why = a.reason.words if a.reason is not None else ""
        return " | ".join(parts + ([f"why: {why}"] if why else []))

    def _annotate(self, image: str, requests, on_confirm, on_undo):
        """The annotator's answers to one image's requests (a PairLabel or SKIP each, or None: it
        quit). An annotator that fails or answers something else is one AnnotatorError line; the
        labels it confirmed before that are in the store already."""
        who = getattr(self.annotator, "name", type(self.annotator).__name__)
        saved = (f"; every label confirmed so far is saved in {self.store.root}" if self.store is not None
                 else "")
        try:
            answers = self.annotator.annotate_image(requests, on_confirm=on_confirm, on_undo=on_undo)
            if answers is None:
                return None
            if not isinstance(answers, (list, tuple)) or len(answers) != len(requests):
                raise AnnotatorError(f"{who}.annotate_image returned {answers!r} for {len(requests)} request(s) "
                                     "of image " + image + "; expected one answer per request or None")
            return [as_answer(x, r, who) for x, r in zip(answers, requests)]
        except AnnotatorError as exc:
            raise AnnotatorError(f"{exc}{saved}") from None
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - a user's annotator may raise anything
            raise AnnotatorError(f"the annotator {who} failed on image {image} ({type(exc).__name__}: {exc})"
                                 f"{saved}") from exc

    def _add_labelled(self, image, rgb, valid, gt, feats, token, labels: list[PairLabel], depth=None) -> None:
        self.cache.add_image(image, np.asarray(token, dtype=np.float32))
        self.known[image] = _Known(rgb, valid, gt, feats, depth)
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
        from ..perception.train import torch_threads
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
