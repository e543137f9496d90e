"""`chungus-bullet label`: the HiL labelling loop over a world's scripted drive or an image folder.

    chungus-bullet label worlds/lot.json --annotator oracle --frames 200     # scripted, seeded
    chungus-bullet label worlds/lot.json                                      # you, in the terminal
    chungus-bullet label my_images/ --annotator terminal --ascii
    chungus-bullet label --resume runs/label-20261212-201500                 # continue a session

Frames: a world (a .json spec, or a kind name: forest | warehouse | lot | dark_lot) is driven by
pure pursuit along the ground-truth planner's path through its task's waypoints, one frame every
--frame-every control ticks (0.1 s); the simulation stands still while the annotator answers. A
folder gives its *.png / *.jpg / *.jpeg images in name order, each at its own size (never resized;
the screen draws a huge one from a smaller copy), named by its file; other files and images that do
not decode are skipped and counted. `--every-image` asks about every image, not only the novel
ones. A folder has no ground truth, so the oracle needs DIR/gt/<stem>.npy beside the images
(float32 HxW traversability in [0, 1]); an optional DIR/sky/<stem>.png (white: sky, or anything
else never to put a crosshair on) is the ignore mask. In the session an image is named by its
file name with its extension and kept as the file's own bytes (images/<file name>).

The session folder (--session, default runs/label-<time>) holds the images, labels.jsonl, the
feature cache, the head and labels.csv (the W-RIZZ pair-label format, in each image's own pixels);
see hil/session.py. `chungus-bullet train SESSION -o head.pt` trains a head on it. The command line
is run/label.py's (its settings come from the run's config tree).
"""
from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import UserError
from .annotators import ANNOTATORS, make_annotator
from .asks import AskRequest, Reason
from .session import IMAGE_SUFFIXES, SessionStore

IMAGE_SIZE = (240, 424)
WORLD_KINDS = ("forest", "warehouse", "lot", "dark_lot")


@dataclass
class Frame:
    """An image of a folder as HilLearner.assess_frame reads a camera frame (a CameraFrame's
    fields, sim/simulator.py): what a photo does not have is None."""
    rgb: np.ndarray
    traversability: np.ndarray | None = None
    sky: np.ndarray | None = None
    segmentation: np.ndarray | None = None
    class_ids: np.ndarray | None = None
    depth: np.ndarray | None = None
    K: np.ndarray | None = None
    T_world_cam: np.ndarray | None = None
    t: float | None = None


# ----------------------------------------------------------------------------- frame sources

def load_world_arg(world: str, seed: int = 0):
    """A world spec from a .json path or a kind name (worlds/<kind>.json when present)."""
    from ..sim.worldspec import load_world
    p = Path(world)
    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
        raise UserError(f"{world}: an image; `label` takes the folder it is in ({p.parent}) or a world")
    if p.is_file() and p.suffix.lower() != ".json":
        raise UserError(f"{world}: neither an image folder, a world .json nor a world kind ({', '.join(WORLD_KINDS)})")
    if p.suffix == ".json" or p.exists():
        if not p.exists():
            raise UserError(f"{world}: no such world file")
        return load_world(p)
    if world in WORLD_KINDS:
        shipped = Path(__file__).resolve().parents[2] / "worlds" / f"{world}.json"
        if shipped.exists() and seed == 0:
            return load_world(shipped)
        from ..sim.generate import generate_world
        return generate_world(world, seed)
    raise UserError(f"{world}: neither an image folder, a world .json nor a world kind ({', '.join(WORLD_KINDS)})")


def world_frames(spec, seed: int = 0, frames: int | None = None, frame_every: int = 5, dt: float = 0.1,
                 renderer: str = "auto", start: int = 0, night_spec=None, night_from: int | None = None,
                 log=None) -> Iterator[tuple[int, object]]:
    """(frame index, CameraFrame) along the scripted drive; frames before `start` are driven
    past without rendering. With `night_spec` (e.g. the dark lot of the same layout), frames from
    `night_from` on are rendered in that world at the same robot pose (the scene changes)."""
    from ..sim.drive import PurePursuit, PursuitConfig
    from ..sim.simulator import SimConfig, Simulator
    if frame_every < 1:
        raise UserError("--frame-every must be >= 1")
    from ..sim.planner import planned_route
    route = planned_route(spec)
    sim = Simulator(spec, SimConfig(renderer=renderer), seed=seed)
    night = Simulator(night_spec, SimConfig(renderer=renderer), seed=seed) if night_spec is not None else None
    try:
        state = sim.reset(spec.task().start)
        if night is not None:
            night.reset(spec.task().start)
        pursuit = PurePursuit(route, 0.6, PursuitConfig(speed=min(0.8, sim.config.max_speed)))
        i = 0
        while frames is None or i < frames:
            if i >= start:
                if night is not None and night_from is not None and i >= night_from:
                    frame = night.camera_at(state.pose)
                else:
                    frame = sim.camera()
                yield i, frame
            i += 1
            if pursuit.done:
                if log:
                    log(f"drive: reached the goal after {i} frames")
                return
            for _ in range(frame_every):
                v, w = pursuit(state.pose)
                state = sim.step(v, w, dt)
                if state.crashed or state.stuck:
                    if log:
                        log(f"drive: {'crashed into ' + str(state.crash_with) if state.crashed else 'stuck'} "
                            f"after {i} frames; stopping")
                    return
    finally:
        sim.close()
        if night is not None:
            night.close()


def folder_files(folder: Path) -> tuple[list[Path], list[str]]:
    """(the images of a folder, sorted; the names of the other files in it, skipped)."""
    images, skipped = [], []
    for p in sorted(folder.iterdir()):
        if p.is_dir() and p.name in ("gt", "sky"):
            continue
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."):
            images.append(p)
        else:
            skipped.append(p.name + ("/" if p.is_dir() else ""))
    return images, skipped


def _imread_quiet(path: Path):
    """cv2.imread without OpenCV's own warnings on a corrupt file (it is said once, in our words)."""
    try:
        logging = cv2.utils.logging
        level = logging.getLogLevel()
        logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    except AttributeError:                      # an OpenCV build without the logging utilities
        return cv2.imread(str(path), cv2.IMREAD_COLOR)
    try:
        return cv2.imread(str(path), cv2.IMREAD_COLOR)
    finally:
        logging.setLogLevel(level)


def image_names(files: list[Path], by_file: bool = True) -> list[str]:
    """Each image's id in the session: its file name, extension included (labels.csv names it so,
    images/ keeps it under that name); by_file=False, a session from before: the name without the
    suffix (with it where two share a stem)."""
    if by_file:
        return [p.name for p in files]
    stems = [p.stem for p in files]
    return [p.stem if stems.count(p.stem) == 1 else p.name.replace(".", "_") for p in files]


def folder_frames(folder: Path, start: int = 0, frames: int | None = None, need_gt: bool = False,
                  log=None, unreadable: list | None = None, by_file: bool = True) -> Iterator[tuple[str, Frame]]:
    """(name, Frame) of every image of a folder at its own size (never stretched), named by its file:
    the session's images, labels.jsonl and labels.csv keep the original names and pixel coordinates.
    Optional ground truth gt/<name>.npy (for the oracle) and sky masks sky/<name>.png. A file that
    does not decode is skipped with a line (its name appended to `unreadable`)."""
    files, skipped = folder_files(folder)
    if not files:
        raise UserError(f"{folder}: no .png/.jpg images")
    if log:
        log(f"{folder}: {len(files)} image files" + (f"; skipped {len(skipped)} other entries: "
                                                f"{', '.join(skipped[:5])}{' ...' if len(skipped) > 5 else ''}"
                                                if skipped else ""))
    gt_dir, sky_dir = folder / "gt", folder / "sky"
    if need_gt and not gt_dir.is_dir():
        raise UserError(f"{folder}: images have no ground truth (no {gt_dir}/<name>.npy), so --annotator oracle "
                        "cannot answer; use --annotator terminal or replay, or label a world")
    for i, (p, name) in enumerate(zip(files, image_names(files, by_file))):
        if frames is not None and i >= frames:
            return
        if i < start:
            continue
        bgr = _imread_quiet(p)
        if bgr is None:
            # a corrupt or truncated file: said and counted, the others are still labelled
            if unreadable is not None:
                unreadable.append(p.name)
            if log:
                log(f"{p}: not a readable image; skipped")
            continue
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        H, W = rgb.shape[:2]
        gt = sky = None
        if (gt_dir / f"{p.stem}.npy").exists():
            gt = np.load(gt_dir / f"{p.stem}.npy").astype(np.float32)
            if gt.shape != (H, W):
                raise UserError(f"{gt_dir / (p.stem + '.npy')}: ground truth {gt.shape} for an image of {(H, W)}")
        elif need_gt:
            raise UserError(f"{p}: no ground truth {gt_dir / (p.stem + '.npy')} for the oracle")
        if (sky_dir / f"{p.stem}.png").exists():
            s = cv2.imread(str(sky_dir / f"{p.stem}.png"), cv2.IMREAD_GRAYSCALE)
            sky = cv2.resize(s, (W, H), interpolation=cv2.INTER_NEAREST) > 127
        yield name, Frame(rgb, gt, sky)


# ----------------------------------------------------------------------------- the command

# the labelling settings a session records; `--resume` takes them from it (the values below for a
# session from before a key was recorded: what labelling used then)
HIL_KEYS = ("selection", "alpha", "metric", "margin", "min_distance", "max_label_depth", "second_gap")
UNRECORDED = {"metric": "l2", "margin": 16, "min_distance": 40.0, "max_label_depth": 6.0, "second_gap": 1}


def _annotator_name(name: str, log) -> str:
    """hil.annotator as `label` reads it: auto is the terminal on a terminal, else the oracle."""
    if name == "auto":
        name = "terminal" if sys.stdin.isatty() and sys.stdout.isatty() else "oracle"
        if name == "oracle":
            log("annotator auto: no terminal, so the scripted oracle answers")
    if name not in ANNOTATORS and ":" not in name:
        raise UserError(f"unknown annotator {name!r}; choose one of {', '.join(ANNOTATORS)} "
                        "or package.module:ClassName")
    return name


def _settings(source, config, resume, frames, frame_every: int, every_image: bool, log) -> tuple[dict, object]:
    """(the session's labelling settings, the open store of `resume` or None). A new session's come
    from the config tree and the arguments; a resumed one's from what it recorded."""
    from ..perception.visibility import MIN_SNR

    h = config.hil
    new = {"source": None if source is None else str(source), **{k: getattr(h, k) for k in HIL_KEYS},
           "alpha": float(h.alpha), "seed": int(config.seed), "frame_every": int(frame_every), "frames": frames,
           "renderer": config.sim.renderer, "annotator": _annotator_name(h.annotator, log),
           "label_noise": float(h.label_noise), "every_image": bool(every_image),
           "min_snr": float(config.perception.min_snr)}
    if not resume:
        if source is None:
            raise UserError("label needs a world or an image folder (or --resume DIR)")
        return new, None
    store = SessionStore.open(resume, kind="label")
    old = store.config
    if source is not None and str(source) != old.get("source"):
        raise UserError(f"{resume} labels {old.get('source')!r}; drop SOURCE or start a new --session")
    rec = {**new, **UNRECORDED, "min_snr": MIN_SNR,
           **{k: v for k, v in old.items() if k not in ("annotator", "label_noise")}}   # as given now
    rec["frames"] = frames if frames is not None else old.get("frames")
    rec["every_image"] = every_image or bool(old.get("every_image", False))
    return rec, store


def _learner_config(config, rec: dict):
    """The learner's HilConfig: the session's settings over the tree's `hil`; the novelty trigger
    alone (the others need a robot that drives and a map); pixels too dark to see never picked
    (perception/visibility.py; only night frames have any)."""
    from dataclasses import replace

    from .config import Triggers
    return replace(config.hil, **{k: rec[k] for k in HIL_KEYS}, seed=int(rec["seed"]), min_snr=float(rec["min_snr"]),
                   triggers=Triggers(unfamiliar="off", reroute=False))


@contextmanager
def _threads(perception):
    """perception.torch_threads (none: torch's choice) and perception.workers for the block."""
    import torch

    from ..perception import workers
    before = torch.get_num_threads()
    if perception.torch_threads is not None:
        # one thread by default: on 2 shared cores a frame took 3-6 s with 2 torch threads vs 0.3 s with 1
        torch.set_num_threads(int(perception.torch_threads))
    try:
        with workers.using(perception.workers):
            yield
    finally:
        torch.set_num_threads(before)


def run_label(source: str | None, config, *, session: str | None = None, resume: str | None = None,
              frames: int | None = None, frame_every: int = 5, every_image: bool = False, annotator_obj=None,
              model=None, log=None) -> dict:
    """The `label` subcommand as a function; returns a summary dict. `source`: a world or an image
    folder; `config`: the run's config tree (run/config.py RunConfig; label reads `hil`, `seed`,
    `sim.renderer`, `perception`'s min_snr and threads, `output`'s show_image and ascii). `resume`:
    continue that session with the settings it recorded (the annotator and threads as given).
    `annotator_obj`: an Annotator instead of hil.annotator's; `model`: a TraversabilityModel."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if frames is not None and frames < 1:
        raise UserError(f"--frames must be >= 1, got {frames}")
    rec, store = _settings(source, config, resume, frames, frame_every, every_image, log)
    src_path = Path(rec["source"])
    is_folder = src_path.is_dir()
    spec = None if is_folder else load_world_arg(rec["source"], rec["seed"])
    if is_folder and rec["annotator"] == "oracle" and not (src_path / "gt").is_dir():
        raise UserError(f"{rec['source']}: images have no ground truth (no {src_path / 'gt'}/<name>.npy), so "
                        "--annotator oracle cannot answer; use --annotator terminal or replay, or label a world")
    # (the terminal annotator checks for a terminal here, after the inputs: a bad one is named first)
    ann = annotator_obj or make_annotator(rec["annotator"], label_noise=config.hil.label_noise, seed=rec["seed"],
                                          replay_file=config.hil.replay_file, show_image=config.output.show_image,
                                          mode="ascii" if config.output.ascii else "auto")
    if store is None:
        store = SessionStore.create(session or f"runs/label-{time.strftime('%Y%m%d-%H%M%S')}",
                                    {**rec, **({"ids": "file"} if is_folder else {})})
    from ..perception.backbone import get_backbone
    from ..perception.head import HIL_HEAD_CONFIG
    from ..perception.model import TraversabilityModel
    from .loop import HilLearner
    with _threads(config.perception):
        if model is None:
            model = TraversabilityModel(get_backbone("auto"), HIL_HEAD_CONFIG, seed=int(rec["seed"]))
        learner = HilLearner(model, ann, _learner_config(config, rec), store=store, log=log)
        return _label_loop(learner, store, rec, spec, is_folder, resume, log)


def _label_loop(learner, store, rec: dict, spec, is_folder: bool, resume, log) -> dict:
    """Show the learner every frame of the source until it ends or the annotator quits; the summary."""
    src_path, frames = Path(rec["source"]), rec["frames"]
    t_wall = time.monotonic()
    asked_frames: list[int] = []
    unreadable: list[str] = []
    quit_, n_frames = False, 0
    try:
        start = 0
        if resume:
            n = learner.restore()
            start = learner.resume_frame() or 0
            log(f"resumed {store.root}: {n} labelled image(s), {len(learner.labels)} label(s); from frame {start}")
        if is_folder:
            by_file = store.config.get("ids") == "file"     # (older sessions: ids without the suffix)
            learner.position = _folder_position(src_path, frames, by_file, store, unreadable)
            it = folder_frames(src_path, start=start, frames=frames, need_gt=rec["annotator"] == "oracle", log=log,
                               unreadable=unreadable, by_file=by_file)
        else:
            it = world_frames(spec, seed=int(rec["seed"]), frames=frames, frame_every=int(rec["frame_every"]),
                              renderer=rec["renderer"], start=start, log=log)
        every = AskRequest(Reason.NOVEL) if rec["every_image"] else None
        for i, frame in it:
            n_frames += 1
            res = learner.observe_frame(i, frame, request=every)
            if res.asked:
                asked_frames.append(i)
            if res.quit:
                quit_ = True
                break
    except KeyboardInterrupt:
        quit_ = True
        log("interrupted: every confirmed label is saved")
    finally:
        csv_path = store.export_csv()
        store.close()
    tot = learner.totals()
    tot["labels"] = len(store.labels)          # every confirmed label, also of an unfinished image
    return {"session": str(store.root), "source": rec["source"], "frames": n_frames, "asked_frames": asked_frames,
            "quit": quit_, "unreadable": unreadable, "labels_csv": str(csv_path),
            "wall_s": round(time.monotonic() - t_wall, 3), **tot}


def _folder_position(src_path: Path, frames, by_file: bool, store, unreadable: list):
    """The prompt's 'n of N' among a folder's readable images (a corrupt file is only known once it
    is read); also points the store at each image's own file."""
    files, _ = folder_files(src_path)
    names = image_names(files, by_file)
    if by_file:                                 # images/<file name>: the file's own bytes
        store.originals = dict(zip(names, files))
    total = min(len(names), frames) if frames is not None else len(names)
    index = {n: k for k, n in enumerate(names)}
    bad_at = {n: k for k, n in enumerate(p.name for p in files)}

    def position(image):
        if image not in index:
            return None
        before = sum(1 for b in unreadable if bad_at.get(b, -1) < index[image])
        return f"{index[image] + 1 - before} of {total - len(unreadable)}"
    return position
