"""Pairwise relative traversability labels, shared by the dataset, the trainer and the HiL loop.

A `PairLabel` compares pixel a = (xa, ya) of image `image_a` with pixel b = (xb, yb) of image
`image_b` (x = column, y = row, in the image's own 240x424 pixel coordinates):
  t = +1: b is more traversable; t = -1: a is more traversable; t = 0: equally traversable.
Intra-image labels have image_a == image_b.

Reference CSV format (W-RIZZ; paper Sec. IV): rows `imageA,imageB,width,height,labels`,
`labels` a ';'-separated list of `(i1,x1,y1,i2,x2,y2,t)` where i = 0 names image A, 1 image B.
"""
from __future__ import annotations

import csv
import os
import re
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .errors import UserError

EQUAL_TOLERANCE = 0.1   # ground-truth values within this are "equal" (oracle and dataset)


@dataclass(frozen=True)
class PairLabel:
    image_a: str
    xa: int
    ya: int
    image_b: str
    xb: int
    yb: int
    t: int          # -1 | 0 | +1

    def __post_init__(self):
        if self.t not in (-1, 0, 1):
            raise ValueError(f"label t must be -1, 0 or 1, got {self.t!r}")

    @property
    def intra(self) -> bool:
        return self.image_a == self.image_b


def relation_from_values(value_a: float, value_b: float, tol: float = EQUAL_TOLERANCE) -> int:
    """Ordinal label from two traversability values: +1 if b is more traversable."""
    d = float(value_b) - float(value_a)
    if abs(d) <= tol + 1e-6:        # float32 maps: 1.0 - float32(0.9) = 0.10000002 is "within 0.1"
        return 0
    return 1 if d > 0 else -1


_TUPLE = re.compile(r"\(\s*([01])\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*([01])\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*(-?1|0)\s*\)")


def write_csv(labels: Iterable[PairLabel], path: str | os.PathLike, width: int = 424, height: int = 240,
              sizes: dict | None = None) -> Path:
    """Group labels by (image_a, image_b) and write the reference CSV (W-RIZZ): a row per image pair,
    with image A's width and height (`sizes`: name -> (width, height); else the camera's) and its
    labels `(i1, x1, y1, i2, x2, y2, t)` in that image's own pixels; t = 1: the second pixel is more
    traversable, -1: the first, 0: equal. Two more columns after the reference's five, widthB and
    heightB, give image B's size (a cross-image row's second image may differ; readers of the
    five-column format ignore them)."""
    groups: dict[tuple[str, str], list[PairLabel]] = defaultdict(list)
    for lab in labels:
        groups[(lab.image_a, lab.image_b)].append(lab)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["imageA", "imageB", "width", "height", "labels", "widthB", "heightB"])
        for (a, b), labs in groups.items():
            cells = ";".join(f"(0,{l.xa},{l.ya},{0 if a == b else 1},{l.xb},{l.yb},{l.t})" for l in labs)
            wa, ha = (sizes or {}).get(a, (width, height))
            wb, hb = (sizes or {}).get(b, (width, height))
            w.writerow([a, b, wa, ha, cells, wb, hb])
    return path


def read_csv(path: str | os.PathLike) -> list[PairLabel]:
    path = Path(path)
    try:
        f = open(path, newline="")
    except FileNotFoundError:
        raise UserError(f"{path}: no such label file") from None
    out: list[PairLabel] = []
    with f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or [h.strip() for h in header[:5]] != ["imageA", "imageB", "width", "height", "labels"]:
            raise UserError(f"{path}: not a pair-label CSV (expected header imageA,imageB,width,height,labels)")
        for lineno, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) < 5:
                raise UserError(f"{path}:{lineno}: expected 5 columns, got {len(row)}")
            a, b = row[0], row[1]
            names = (a, b)
            for m in _TUPLE.finditer(row[4]):
                i1, x1, y1, i2, x2, y2, t = (int(g) for g in m.groups())
                out.append(PairLabel(names[i1], x1, y1, names[i2], x2, y2, t))
    return out
