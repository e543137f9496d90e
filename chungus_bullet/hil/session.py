"""Session store: one folder that never loses a confirmed label.

Layout of a session folder::

    session.json        settings of the session (source, seed, selection, alpha, ...), atomic
    images/<id>.png     every image shown to the annotator (lossless), written before asking; an
                        image of a folder (`label DIR`) is its file's own bytes, images/<file name>
    images/<id>.sky.png sky mask (when known), images/<id>.gt.npy ground truth (when known)
    labels.jsonl        append-only journal, one JSON object a line, flushed + fsynced per line:
                          {"op": "label", "seq", "frame", "image", "pair", "image_a", "xa", "ya",
                           "image_b", "xb", "yb", "t", "strategy", "annotation_s", "wall"}
                          {"op": "undo", "seq", "undo_seq"}   takes back label `undo_seq`
                          {"op": "done", "seq", "image", "frame"}   all pairs of `image` confirmed
    features.npz        feature cache (class tokens + features at labelled pixels), atomic
    head.pt             the current head, with the label count and digest it was trained on, atomic
    labels.csv          export in the reference CSV format (labels.write_csv), atomic

Crash safety: the journal is append-only and fsynced per record, every other file is written to a
temporary name, fsynced and moved into place with os.replace (and the folder fsynced). A SIGKILL
therefore loses at most the label being entered; a torn last journal line (the process died
mid-write) is ignored and cut off when the session is opened again.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import UserError
from ..labels import PairLabel, write_csv

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")      # a folder's images (hil/commands.py)

SESSION_VERSION = 1


@dataclass(frozen=True)
class LabelRecord:
    seq: int
    frame: str
    image: str          # the novel image this pair was asked for
    pair: int           # 0 = intra, 1 = cross
    label: PairLabel
    strategy: str = ""
    annotation_s: float = 0.0


@dataclass
class SessionState:
    labels: list[LabelRecord] = field(default_factory=list)   # undo applied, in confirmation order
    done: list[tuple[str, str]] = field(default_factory=list)  # (image, frame) fully labelled, in order

    def labels_of(self, image: str) -> list[LabelRecord]:
        return [r for r in self.labels if r.image == image]


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


def png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of a PNG from its header (the session's images; no decoding), None if not one."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of a session image (a PNG from its header, any other by decoding it)."""
    if path.suffix.lower() == ".png":
        return png_size(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return None if img is None else (int(img.shape[1]), int(img.shape[0]))


def _parse_journal(path: Path) -> tuple[list[dict], int]:
    """Records of the journal and the byte length of its valid prefix (a torn tail is dropped)."""
    records: list[dict] = []
    valid_end = 0
    with open(path, "rb") as f:
        data = f.read()
    pos = 0
    lines = data.split(b"\n")
    for i, line in enumerate(lines):
        last = i == len(lines) - 1
        end = pos + len(line) + (0 if last else 1)
        if line.strip():
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or "op" not in rec:
                    raise ValueError("not a record")
            except (ValueError, UnicodeDecodeError):
                if last or all(not l.strip() for l in lines[i + 1:]):
                    break   # torn last line: the process died while writing it
                raise UserError(f"{path}: line {i + 1} is not a label record; the journal was edited by hand?") from None
            if last:
                # complete JSON but no newline: keep it, the writer adds the newline
                records.append(rec)
                valid_end = end
                break
            records.append(rec)
        valid_end = end
        pos = end
    return records, valid_end


def _apply_journal(records: list[dict]) -> SessionState:
    state = SessionState()
    by_seq: dict[int, LabelRecord] = {}
    order: list[int] = []
    for rec in records:
        op = rec["op"]
        if op == "label":
            lab = PairLabel(rec["image_a"], int(rec["xa"]), int(rec["ya"]),
                            rec["image_b"], int(rec["xb"]), int(rec["yb"]), int(rec["t"]))
            lr = LabelRecord(int(rec["seq"]), str(rec.get("frame", rec.get("image"))), str(rec["image"]),
                             int(rec.get("pair", 0)), lab, str(rec.get("strategy", "")),
                             float(rec.get("annotation_s", 0.0)))
            by_seq[lr.seq] = lr
            order.append(lr.seq)
        elif op == "undo":
            s = int(rec["undo_seq"])
            by_seq.pop(s, None)
        elif op == "done":
            state.done.append((str(rec["image"]), str(rec.get("frame", rec["image"]))))
    state.labels = [by_seq[s] for s in order if s in by_seq]
    return state


def read_label_records(path: str | os.PathLike) -> list[LabelRecord]:
    """The labels of a journal (undo applied), without opening the session for writing."""
    path = Path(path)
    records, _ = _parse_journal(path)
    return _apply_journal(records).labels


def labels_digest(labels: list[PairLabel]) -> str:
    h = hashlib.sha256()
    for l in labels:
        h.update(f"{l.image_a},{l.xa},{l.ya},{l.image_b},{l.xb},{l.yb},{l.t};".encode())
    return h.hexdigest()


def session_kind(config: dict) -> str:
    """"run" (the session a `chungus-bullet run` records) or "label" (a world's scripted drive or an
    image folder, `chungus-bullet label`)."""
    return "run" if config.get("source") == "run" else "label"


class SessionStore:
    """A session folder (see the module docstring). Use `SessionStore.create` or `.open`."""

    def __init__(self, root: Path, config: dict, state: SessionState, next_seq: int):
        self.root = root
        self.config = config
        self.state = state
        self._seq = next_seq
        self.originals: dict[str, Path] = {}      # image id -> its file (a folder session), copied as is
        self._journal = open(root / "labels.jsonl", "ab", buffering=0)

    # -- opening ----------------------------------------------------------------------------
    @classmethod
    def create(cls, root: str | os.PathLike, config: dict | None = None) -> SessionStore:
        root = Path(root)
        if (root / "labels.jsonl").exists() or (root / "session.json").exists():
            raise UserError(f"{root}: already a session folder; continue it with --resume {root}")
        if root.exists() and not root.is_dir():
            raise UserError(f"{root}: exists and is not a folder")
        (root / "images").mkdir(parents=True, exist_ok=True)
        meta = {"version": SESSION_VERSION, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "config": dict(config or {})}
        atomic_write_bytes(root / "session.json", (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
        with open(root / "labels.jsonl", "ab") as f:
            os.fsync(f.fileno())
        _fsync_dir(root)
        return cls(root, meta["config"], SessionState(), 0)

    @classmethod
    def open(cls, root: str | os.PathLike, kind: str | None = None) -> SessionStore:
        """The session in `root`; `kind` ("run" or "label"): the wrong kind of session is refused
        before anything in the folder is touched."""
        root = Path(root)
        meta_path = root / "session.json"
        if not meta_path.exists():
            raise UserError(f"{root}: not a session folder (no session.json)")
        try:
            meta = json.loads(meta_path.read_text())
        except ValueError:
            raise UserError(f"{meta_path}: unreadable session settings") from None
        if meta.get("version") != SESSION_VERSION:
            raise UserError(f"{meta_path}: session version {meta.get('version')!r}, this build reads {SESSION_VERSION}")
        if kind is not None and session_kind(meta.get("config", {})) != kind:
            src = meta.get("config", {}).get("source")
            if kind == "run":
                raise UserError(f"{root}: a `label` session of {src!r}, not a run's; continue it with "
                                f"`chungus-bullet label --resume {root}`")
            raise UserError(f"{root}: the session of a `chungus-bullet run`, not a `label` session; continue it "
                            f"with `chungus-bullet run --resume {root}`")
        journal = root / "labels.jsonl"
        if not journal.exists():
            journal.touch()
        records, valid_end = _parse_journal(journal)
        size = journal.stat().st_size
        if valid_end < size:
            with open(journal, "r+b") as f:       # cut off the torn tail
                f.truncate(valid_end)
                os.fsync(f.fileno())
        with open(journal, "rb") as f:
            data = f.read()
        if data and not data.endswith(b"\n"):
            with open(journal, "ab") as f:
                f.write(b"\n")
                os.fsync(f.fileno())
        next_seq = 1 + max((int(r.get("seq", -1)) for r in records), default=-1)
        (root / "images").mkdir(exist_ok=True)
        return cls(root, meta.get("config", {}), _apply_journal(records), next_seq)

    def close(self) -> None:
        if not self._journal.closed:
            self._journal.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- journal ----------------------------------------------------------------------------
    def _append(self, rec: dict) -> int:
        rec = {"seq": self._seq, **rec}
        self._seq += 1
        self._journal.write((json.dumps(rec, sort_keys=True) + "\n").encode())
        os.fsync(self._journal.fileno())
        return rec["seq"]

    def append_label(self, frame: str, image: str, pair: int, label: PairLabel, strategy: str = "",
                     annotation_s: float = 0.0) -> LabelRecord:
        seq = self._append({"op": "label", "frame": str(frame), "image": str(image), "pair": int(pair),
                            "image_a": label.image_a, "xa": label.xa, "ya": label.ya,
                            "image_b": label.image_b, "xb": label.xb, "yb": label.yb, "t": label.t,
                            "strategy": strategy, "annotation_s": round(float(annotation_s), 4),
                            "wall": round(time.time(), 3)})
        rec = LabelRecord(seq, str(frame), str(image), int(pair), label, strategy, float(annotation_s))
        self.state.labels.append(rec)
        return rec

    def undo_last(self, image: str) -> LabelRecord | None:
        """Take back the last confirmed label of `image` (None if it has none)."""
        mine = self.state.labels_of(image)
        if not mine:
            return None
        last = mine[-1]
        self._append({"op": "undo", "undo_seq": last.seq})
        self.state.labels.remove(last)
        return last

    def mark_done(self, image: str, frame: str) -> None:
        self._append({"op": "done", "image": str(image), "frame": str(frame)})
        self.state.done.append((str(image), str(frame)))

    @property
    def labels(self) -> list[PairLabel]:
        return [r.label for r in self.state.labels]

    def done_images(self) -> list[str]:
        return [i for i, _ in self.state.done]

    # -- images -----------------------------------------------------------------------------
    def image_path(self, image: str) -> Path:
        if Path(image).suffix.lower() in IMAGE_SUFFIXES:       # a folder's file, by its own name
            return self.root / "images" / image
        return self.root / "images" / f"{image}.png"

    def save_image(self, image: str, rgb: np.ndarray, sky: np.ndarray | None = None,
                   gt: np.ndarray | None = None) -> None:
        p = self.image_path(image)
        original = self.originals.get(image)
        if not p.exists() and original is not None:          # the file's own bytes, never re-encoded
            atomic_write_bytes(p, Path(original).read_bytes())
        elif not p.exists():
            ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
            if not ok:
                raise UserError(f"could not encode image {image} as PNG")
            atomic_write_bytes(p, buf.tobytes())
        if sky is not None and not (self.root / "images" / f"{image}.sky.png").exists():
            ok, buf = cv2.imencode(".png", sky.astype(np.uint8) * 255)
            atomic_write_bytes(self.root / "images" / f"{image}.sky.png", buf.tobytes())
        if gt is not None and not (self.root / "images" / f"{image}.gt.npy").exists():
            import io
            bio = io.BytesIO()
            np.save(bio, gt.astype(np.float32))
            atomic_write_bytes(self.root / "images" / f"{image}.gt.npy", bio.getvalue())

    def load_image(self, image: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        p = self.image_path(image)
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise UserError(f"{p}: missing or unreadable session image")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        sp = self.root / "images" / f"{image}.sky.png"
        sky = cv2.imread(str(sp), cv2.IMREAD_GRAYSCALE) > 127 if sp.exists() else None
        gp = self.root / "images" / f"{image}.gt.npy"
        gt = np.load(gp) if gp.exists() else None
        return rgb, sky, gt

    # -- head, cache, export ------------------------------------------------------------------
    def save_head(self, model, labels: list[PairLabel]) -> None:
        import io

        import torch
        bio = io.BytesIO()
        torch.save({"state": model.state_dict(), "n_labels": len(labels), "digest": labels_digest(labels)}, bio)
        atomic_write_bytes(self.root / "head.pt", bio.getvalue())

    def load_head(self) -> dict | None:
        p = self.root / "head.pt"
        if not p.exists():
            return None
        import torch
        try:
            return torch.load(p, map_location="cpu", weights_only=False)
        except Exception:
            return None

    def save_cache(self, cache) -> None:
        """Write the feature cache (FeatureCache.save writes a temporary file and replaces)."""
        cache.save(self.root / "features.npz")
        _fsync_dir(self.root)

    def export_csv(self, path: str | os.PathLike | None = None) -> Path:
        path = Path(path) if path else self.root / "labels.csv"
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        sizes = {}
        for name in {n for lab in self.labels for n in (lab.image_a, lab.image_b)}:
            size = image_size(self.image_path(name))
            if size is not None:
                sizes[name] = size                               # each image's own (width, height)
        write_csv(self.labels, tmp, sizes=sizes)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
        return path

    def update_config(self, **changes: Any) -> None:
        meta = json.loads((self.root / "session.json").read_text())
        meta["config"].update(changes)
        self.config = meta["config"]
        atomic_write_bytes(self.root / "session.json", (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
