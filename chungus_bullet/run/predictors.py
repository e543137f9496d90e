"""What feeds a camera map its per-pixel traversability: a fixed head (Big CHUNGUS) or the HiL
learner (CHUNGUS), each a `nav.methods.Predictor`:

    trav, pending = predictor.assess(frame, tick, visible, at)   # pending: ask first (the episode brakes)
    trav, event = predictor.ask(pending)                         # label, retrain, predict again
"""
from __future__ import annotations

import numpy as np

from ..hil.asks import AskRequest
from ..hil.loop import image_id_for
from ..nav.methods import FixedPredictor, MethodEvent
from .records import NoveltyRow


class ModelPredictor(FixedPredictor):
    """Big CHUNGUS: a fixed head, no labels asked."""

    def __init__(self, model, familiarity_gate: bool = True):
        self.model = model
        self.gate = familiarity_gate
        super().__init__(lambda frame: navigation(self.model, frame.rgb, self.gate))

    @property
    def backbone_name(self) -> str:
        return self.model.backbone.name


def navigation(model, rgb, gate: bool):
    """What the map fuses of one image: with the model's `evaluate` "reads", evaluated only where
    the map reads it (perception/pointwise.py; docs/ARCHITECTURE.md, "Perception speed"), else
    the whole frame."""
    if model.evaluate == "reads":
        return model.navigation_deferred(model.predict_deferred(model.features(rgb)), gate)
    return model.navigation_traversability(model.predict(rgb), gate)


def project_point(xyz, frame, tolerance: float = 0.3) -> tuple[float, float] | None:
    """Pixel (x, y) of world point `xyz` in a CameraFrame (K, T_world_cam, depth), or None when it
    is behind the camera, outside the image or hidden (the depth there is `tolerance` + 5% nearer)."""
    T = np.asarray(frame.T_world_cam, float)
    p = T[:3, :3].T @ (np.asarray(xyz, float) - T[:3, 3])
    if p[2] <= 0.2:
        return None
    K = np.asarray(frame.K, float)
    u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
    h, w = np.asarray(frame.depth).shape
    ui, vi = int(round(u)), int(round(v))
    if not (0 <= ui < w and 0 <= vi < h):
        return None
    if float(frame.depth[vi, ui]) < p[2] - tolerance - 0.05 * p[2]:
        return None
    return float(u), float(v)


class HilPredictor:
    """CHUNGUS: the HiL learner assesses every frame; a trigger outside it (nav/reroute.py) hands
    it at most one AskRequest at a time (`request`), asked about in the first frame that shows its
    target, up to the request's `until` tick. With `record_novelty`, a NoveltyRow per frame looked
    at (`novelty_rows`, and `novelty_prior`: the tokens the index held before the first; novelty.npz)."""

    def __init__(self, learner, max_images: int | None = None, familiarity_gate: bool = True,
                 record_novelty: bool = False):
        self.learner = learner
        self.max_images = max_images
        self.gate = familiarity_gate
        self.pending: AskRequest | None = None   # the one pending request
        self.last_result = None                  # the last frame's ObserveResult (the log's threshold)
        self.novelty_rows: list[NoveltyRow] | None = [] if record_novelty else None
        self.novelty_prior = learner.index.vectors().copy() if record_novelty else None
        self._at = None                          # (t, x, y, yaw) of the frame being assessed
        self._known = False                      # ... it was labelled already
        self._tick = 0                           # ... and its tick

    @property
    def backbone_name(self) -> str:
        return self.learner.model.backbone.name

    def on_tick(self, state) -> None:
        pass

    def stats(self) -> dict:
        return {}

    def status(self) -> str:
        tot = self.learner.totals()
        return f"labels {tot['labels']} ({tot['images_labelled']} img)"

    @property
    def capped(self) -> bool:
        """The label budget is spent: no more asks."""
        return self.max_images is not None and len(self.learner.known) >= self.max_images

    @property
    def can_request(self) -> bool:
        return self.pending is None and not self.capped

    def request(self, req: AskRequest) -> None:
        self.pending = req

    def _nav(self, pred):
        # deferred for a deferred prediction, else the array
        return self.learner.model.navigation_deferred(pred, self.gate)

    def assess(self, frame, tick, visible=None, at=None):
        self._at = at
        if self.capped:
            self.pending = None
            return navigation(self.learner.model, frame.rgb, self.gate), None
        req, pixel = self.pending, None
        if req is not None and req.until is not None and tick >= req.until:
            req = self.pending = None                       # its target never came into view
        if req is not None:
            pixel = project_point(req.target, frame) if req.target is not None else None
            if req.target is not None and pixel is None:
                req = None                                  # out of this view: look again next frame
            else:
                self.pending = None
        self._known = self.novelty_rows is not None and image_id_for(tick) in self.learner.known
        a = self.learner.assess_frame(int(tick), frame, request=req, visible=visible, target=pixel)
        if a.reason is None:
            return self._nav(a.prediction), self._done(int(tick), a.result())
        self._tick = int(tick)
        return None, a

    def _done(self, tick: int, res):
        self.last_result = res
        if self.novelty_rows is not None:
            self.novelty_rows.append(NoveltyRow.of(tick, self._at, res, self._known))
        return None

    def ask(self, a):
        res = self.learner.ask(a)
        self._done(self._tick, res)
        trav = self._nav(res.prediction)
        if not res.asked:
            return trav, None
        return trav, MethodEvent(res.frame_id, len(res.labels), res.annotation_s, res.annotation_wall_s,
                                 res.retrain_s, quit=res.quit, reason=res.reason)
