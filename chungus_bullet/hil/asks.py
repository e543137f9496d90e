"""Why the robot stops and asks: one enum of reasons and the request a trigger hands the learner.

A trigger returns an `AskRequest` or nothing; the learner holds at most one pending request
(docs/ARCHITECTURE.md, "Asks"). The novelty trigger (paper Sec. III-C) is the paper's; the
other reasons are ours, each switchable off in the config tree (`hil.triggers`).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Reason(str, Enum):
    NOVEL = "novel"              # the image's class token is far from every labelled one (paper)
    UNFAMILIAR = "unfamiliar"    # a near raised blob the head was never taught about is in view
    REROUTE = "reroute"          # a new view made the route much longer: ask about what closed it

    @property
    def words(self) -> str:
        """The reason in plain words (episode log, terminal UI)."""
        return _WORDS[self][0]

    @property
    def short(self) -> str:
        """A few words, for narrow terminals."""
        return _WORDS[self][1]


_WORDS = {
    Reason.NOVEL: ("novel: unlike every image labelled so far", "novel"),
    Reason.UNFAMILIAR: ("unfamiliar: what is this?", "unfamiliar"),
    Reason.REROUTE: ("re-routed: is this really an obstacle?", "re-routed"),
}


@dataclass(frozen=True)
class AskRequest:
    """Ask about the next frame that shows `target`, whatever its novelty (a trigger's request).

    target: world point (x, y, z) the first pixel of the intra pair goes on (None: any pixel);
    until: the last control tick on which a frame may still be asked (the target may be out of
    view for a while)."""
    reason: Reason
    target: tuple[float, float, float] | None = None
    until: int | None = None


def counted(n: int, word: str) -> str:
    """"1 label", "2 labels", "0 images": a count and its noun, singular or plural."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


class _Skip:
    def __repr__(self) -> str:
        return "SKIP"


SKIP = _Skip()              # an annotator's answer that gives no label for a pair ("can't tell")
