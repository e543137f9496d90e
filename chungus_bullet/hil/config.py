"""The HiL learner's settings: the `hil` section of the run's config tree (run/config.py).

The paper's (Sec. III-B, III-C): alpha, selection, the novelty index; ours, each documented as
such: the label depth limit, the second image's gap, the budget and the triggers beyond novelty.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..errors import UserError
from ..settings import documented, setting
from .selection import SelectionConfig

UNFAMILIAR_RAISED = 0.05         # [m] a pixel this far above the ground stands up (the unfamiliar
                                 #     trigger's "raised"; as the map's SHADOW_RAISED)
ANNOTATORS = ("auto", "terminal", "oracle", "replay")


@documented
@dataclass(frozen=True)
class Triggers:
    """The asks that are ours, not the paper's (hil/asks.py); `unfamiliar = "off"` and
    `reroute = false` leave the paper's novelty trigger alone (configs/paper.toml)."""
    unfamiliar: str = setting("raised", "off | raised: also ask when a blob within 3 m that is unlike every "
                                        "labelled pixel, that the head would call ground and that stands up from "
                                        "the ground (depth: a rock, a log, a block - not a lit patch of asphalt) is "
                                        "in view, however familiar the image (ours: selection.unfamiliar_blob; "
                                        "docs/RESULTS.md)")
    unfamiliar_interval: int = setting(10, "frames between two unfamiliar asks")
    reroute: bool = setting(True, "also ask when a new view made the guide's route much longer, about the map "
                                  "cell that closed the way (ours: nav/reroute.py; docs/RESULTS.md)")
    reroute_interval_s: float = setting(10.0, "[s] of driving between two re-route asks")

    def __post_init__(self):
        if self.unfamiliar not in ("off", "raised"):
            raise UserError(f"unfamiliar must be off or raised, got {self.unfamiliar!r}")
        if not (isinstance(self.unfamiliar_interval, int) and self.unfamiliar_interval >= 1):
            raise UserError(f"unfamiliar_interval must be an integer >= 1 (frames), got {self.unfamiliar_interval!r}")
        if not self.reroute_interval_s > 0:
            raise UserError(f"reroute_interval_s must be positive, got {self.reroute_interval_s!r}")


@documented
@dataclass(frozen=True)
class HilConfig:
    """The HiL learner: when it asks, which pixels it picks, who answers (paper Sec. III-B, III-C)."""
    alpha: float = setting(1.0, "novelty threshold tau = mu + alpha * sigma (paper: 1, 2, 3)")
    selection: str = setting("smart", "random | smart | smart-both | manual (paper Table III)")
    metric: str = setting("l2", "novelty index metric: l2 | cosine")
    margin: int = setting(16, "[px] never pick pixels closer to the border")
    min_distance: float = setting(40.0, "[px] minimum distance of an intra pair's pixels")
    max_label_depth: float | None = setting(6.0, "[m] ours, simulator frames: pixels farther than this (beyond "
                                                 "the map's traversability range) are not picked - a label on the "
                                                 "far background never reaches the map; none: any depth")
    second_gap: int = setting(1, "frames looked at from the first image to the second. While the index has one "
                                 "image every frame is novel; 1 asks the very next frame (0.3 s later in an "
                                 "episode), whose distance to the first becomes the first threshold; a larger gap "
                                 "asks later (ours; docs/RESULTS.md)")
    max_images: int | None = setting(None, "ask at most this many images, then drive on what was learned (a "
                                           "label budget; none: as the triggers say)")
    triggers: Triggers = setting(Triggers(), "the asks beyond the paper's novelty trigger")
    annotator: str = setting("auto", "run: who answers - terminal | oracle | replay | package.module:Class (your "
                                     "own, hil/annotators.py); auto: terminal when stdin and stdout are terminals, "
                                     "else oracle (and says so)")
    label_noise: float = setting(0.0, "oracle: probability of a wrong answer")
    replay_file: str | None = setting(None, "replay annotator: the labels to replay (a session folder or file)")
    min_snr: float = setting(0.0, "(from perception.min_snr) simulator frames: pixels whose brightness is under "
                                  "this many of the camera's noise std (perception/visibility.py) are not picked - "
                                  "nobody can say what a black pixel is")
    seed: int = setting(0, "(from the run's seed) the learner's random streams are split from it")

    DERIVED: ClassVar[tuple[str, ...]] = ("min_snr", "seed")   # set by the run, not in its config file

    def __post_init__(self):
        if not (isinstance(self.alpha, (int, float)) and math.isfinite(self.alpha) and self.alpha >= 0):
            raise UserError(f"alpha must be a finite number >= 0, got {self.alpha!r}")
        if self.metric not in ("l2", "cosine"):
            raise UserError(f"novelty metric must be l2 or cosine, got {self.metric!r}")
        if not (isinstance(self.second_gap, int) and self.second_gap >= 1):
            raise UserError(f"second_gap must be an integer >= 1 (frames), got {self.second_gap!r}")
        if not self.min_snr >= 0:
            raise UserError(f"min_snr must be >= 0, got {self.min_snr!r}")
        if self.max_label_depth is not None and not self.max_label_depth > 0:
            raise UserError(f"max label depth must be positive, got {self.max_label_depth!r}")
        if self.max_images is not None and not (isinstance(self.max_images, int) and self.max_images >= 1):
            raise UserError(f"max_images must be an integer >= 1, got {self.max_images!r}")
        if self.annotator not in ANNOTATORS and not _is_class_path(self.annotator):
            raise UserError(f"annotator must be one of {', '.join(ANNOTATORS)} or package.module:ClassName, "
                            f"got {self.annotator!r}")
        if not 0.0 <= self.label_noise <= 1.0:
            raise UserError(f"label_noise must be a probability in [0, 1], got {self.label_noise!r}")
        SelectionConfig(self.selection, self.margin, self.min_distance)   # validates


def _is_class_path(text: str) -> bool:
    """"package.module:ClassName" (a user's annotator, loaded when the run starts)."""
    mod, sep, cls = text.partition(":")
    return bool(sep) and all(p.isidentifier() for p in mod.split(".")) and cls.isidentifier()
