"""Resume snapshots of a running episode (docs/ARCHITECTURE.md, "Resume").

    snap = DriveSnapshot(session_dir)
    snap.save(phase, loop, externals)          # at every ask (before it) and every label event (after)
    loop = snap.load(externals)                # run --resume: the loop's state, to drive on from

A snapshot is the episode loop's own state (trajectory, label events, clocks, the method with its
map and the HiL learner - head, novelty index, feature cache, RNG streams -, the controller with its
warm start and generator, the re-route trigger, the pending Ask) pickled, plus the env's
(JackalNavEnv.snapshot: the tick, the waypoint follower, the stuck rule) and inside it the
simulator's (Simulator.snapshot: pybullet's .bullet state, the sim clock, the odometry,
the camera noise generator). What a fresh run builds the same way is not pickled but handed back
on load (`externals`: the simulator, the annotator, the session store, the frozen backbone, the
learner's callbacks). Each labelled image's arrays are written once, beside the snapshot
(`known/<image>.npz`), and its backbone features are computed again on load (the backbone is
deterministic), as are the interrupted ask's, so a snapshot stays about the size of one frame's
prediction however many images were labelled.

Files, in the session folder: `drive/state.pkl` (atomic: a kill leaves the previous one) and
`drive/known/`. `phase` is "ask" (the robot has braked, the ask `pending` is about to be put to
the annotator: a resume asks it again, its confirmed pairs kept) or "event" (a label event is done:
a resume drives on).
"""
from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..hil.session import atomic_write_bytes

SNAPSHOT_VERSION = 3
FOLDER = "drive"
PENDING_FEATS = "\0pending"       # the interrupted ask's image features: computed again on load


class _Pickler(pickle.Pickler):
    def __init__(self, f, externals: dict[int, str], known: dict[int, str]):
        super().__init__(f, protocol=pickle.HIGHEST_PROTOCOL)
        self._ext = externals
        self._known = known

    def persistent_id(self, obj):
        key = self._ext.get(id(obj))
        if key is not None:
            return ("ext", key)
        name = self._known.get(id(obj))
        if name is not None:
            return ("known", name)
        return None


class _Unpickler(pickle.Unpickler):
    def __init__(self, f, externals: dict, load_known):
        super().__init__(f)
        self._ext = externals
        self._load_known = load_known

    def persistent_load(self, pid):
        kind, key = pid
        if kind == "ext":
            if key not in self._ext:
                raise pickle.UnpicklingError(f"the snapshot needs {key!r}, which this run does not have")
            return self._ext[key]
        return self._load_known(key)


class DriveSnapshot:
    def __init__(self, session_dir: str | Path):
        self.root = Path(session_dir) / FOLDER
        self.path = self.root / "state.pkl"

    def exists(self) -> bool:
        return self.path.is_file()

    def remove(self) -> None:
        import shutil

        shutil.rmtree(self.root, ignore_errors=True)

    def _known_path(self, image: str) -> Path:
        return self.root / "known" / f"{image}.npz"

    def save(self, phase: str, loop: dict, externals: dict[str, object], learner=None) -> None:
        """Write the loop state `loop` (a dict of picklable values) atomically; objects in
        `externals` (name -> object) are stored by name only."""
        ext = {id(o): k for k, o in externals.items() if o is not None}
        known = {}
        if learner is not None:
            (self.root / "known").mkdir(parents=True, exist_ok=True)
            for image, k in learner.known.items():
                known[id(k)] = image
                p = self._known_path(image)
                if not p.exists():
                    bio = io.BytesIO()
                    arrays = {"rgb": k.rgb, "valid": k.valid}
                    arrays.update({n: v for n, v in (("gt", k.gt), ("depth", k.depth)) if v is not None})
                    np.savez(bio, **arrays)
                    atomic_write_bytes(p, bio.getvalue())
        pending = loop.get("pending")                  # a nav.methods.Ask, or None
        pending_rgb = None
        a = pending.assessment if pending is not None else None
        if a is not None and a.feats is not None and a.rgb is not None:
            known[id(a.feats)] = PENDING_FEATS          # (the bulk of an ask's snapshot; the backbone is
                                                        # deterministic, and the learner computed them so)
            pending_rgb = a.rgb
        self.root.mkdir(parents=True, exist_ok=True)
        bio = io.BytesIO()
        # a header first: the pending image, so that loading computes its features once and every
        # reference to them (the ask, a deferred prediction) gets that one object back
        pickle.dump({"version": SNAPSHOT_VERSION, "pending_rgb": pending_rgb}, bio)
        _Pickler(bio, ext, known).dump({"version": SNAPSHOT_VERSION, "phase": phase, "loop": loop})
        atomic_write_bytes(self.path, bio.getvalue())

    def load(self, externals: dict[str, object], model=None) -> tuple[str, dict]:
        """(phase, loop) of the snapshot; labelled images get their features from `model` again."""
        from ..hil.loop import _Known

        pending_feats = []

        def load_known(image: str):
            if image == PENDING_FEATS:
                return pending_feats[0]
            try:
                with np.load(self._known_path(image)) as z:
                    arrays = {n: z[n] for n in z.files}
            except (OSError, ValueError) as exc:
                raise UserError(f"{self._known_path(image)}: unreadable ({exc}); the drive cannot go on from "
                                f"its snapshot") from None
            feats = model.features(arrays["rgb"]) if model is not None else None
            return _Known(arrays["rgb"], arrays["valid"], arrays.get("gt"), feats, arrays.get("depth"))

        try:
            with open(self.path, "rb") as f:
                head = pickle.load(f)
                if head.get("version") == SNAPSHOT_VERSION and head.get("pending_rgb") is not None:
                    pending_feats.append(model.features(head["pending_rgb"]) if model is not None else None)
                data = _Unpickler(f, externals, load_known).load()
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError) as exc:
            raise UserError(f"{self.path}: unreadable drive snapshot ({type(exc).__name__}: {exc})") from None
        if data.get("version") != SNAPSHOT_VERSION:
            raise UserError(f"{self.path}: snapshot version {data.get('version')!r}, this build reads "
                            f"{SNAPSHOT_VERSION}")
        return data["phase"], data["loop"]


def recorded_config(cfg) -> dict:
    """The run's config for its session (run --resume lays its flags over it); a world file by
    its absolute path, so a resume from another folder finds it."""
    from .config import outcome_record

    rec = outcome_record(cfg)
    if str(cfg.world).endswith(".json") and Path(cfg.world).is_file():
        rec["world"] = str(Path(cfg.world).resolve())
    return rec


def drive_externals(sim, learner) -> dict:
    """What a drive snapshot names instead of pickling: a resumed run builds them afresh."""
    if learner is None:
        return {"sim": sim}
    return {"sim": sim, "annotator": learner.annotator, "store": learner.store,
            "backbone": getattr(learner.model, "backbone", None), "log": learner.log,
            "on_pause": learner.on_pause, "on_resume": learner.on_resume, "position": learner.position}
