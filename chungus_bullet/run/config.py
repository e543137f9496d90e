"""The run's config tree: one frozen dataclass per section, the paper's values as defaults unless a
field says it is ours (docs/ARCHITECTURE.md, "The config tree"; docs/RESULTS.md: what each buys).

    cfg = load_config("my.toml", ["hil.alpha=2", "mppi.num_samples=2048"])   # file + overrides
    cfg = RunConfig().updated({"method": "lidar", "output.dir": "out/x"})      # from Python
    print(to_toml(cfg))                                                       # `run --print-config`

Sections: `sim` and `perception`, `limits` and `output` are declared here; `hil` (HilConfig,
hil/config.py), `map` (MapConfig, nav/elevation.py), `mppi` (MPPIConfig, nav/mppi.py) and `wvn`
(WvnConfig, wvn/config.py) are the stages' own configs. Each field is declared and documented
once, where it is used: `setting(default, "doc")` (settings.py) keeps the doc as the field's
metadata, which `to_toml`, `help()` and editors read. A stage config's DERIVED
fields are set by the run from other settings (the map's bounds from the world, MPPI's speed
limits from `sim`, every seed from `seed`) and are not in a config file.

A config file is TOML with the same tree (configs/default.toml, configs/paper.toml); a key it
leaves out keeps its default; `"none"` stands for an unset value (e.g. `limits.timeout_s = "none"`).
Unknown keys, wrong types and bad values raise UserError naming the key, before anything runs.
"""
from __future__ import annotations

import dataclasses
import json
import math
import textwrap
import types
import typing
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

import tomllib

from ..errors import UserError
from ..hil.config import HilConfig
from ..nav.elevation import MapConfig
from ..nav.methods import METHODS
from ..nav.mppi import MPPIConfig
from ..perception.visibility import MIN_SNR
from ..settings import documented, field_docs, setting
from ..wvn.config import WvnConfig

NONE = "none"                    # how a config file writes an unset (None) value
BACKBONE_CHOICES = ("auto", "embedded", "embedded-geo", "embedded-inv", "dinov2-vits14")


@documented
@dataclass(frozen=True)
class SimSection:
    """The simulator: renderer, control period, speed limits, sensor rates."""
    renderer: str = setting("auto", "auto | egl | tiny (EGL renders through Mesa on the CPU; tiny: pybullet's "
                                    "TinyRenderer, the fallback)")
    control_dt: float = setting(0.1, "[s] control period (10 Hz)")
    max_speed: float = setting(0.8, "[m/s] the robot's and the controller's speed limit (the paper's runs "
                                    "average ~0.8 m/s)")
    max_yaw_rate: float = setting(1.5, "[rad/s] the robot's and the controller's yaw-rate limit")
    perception_every: int = setting(3, "camera + prediction + map fusion every n control ticks (3.3 Hz)")
    lidar_every: int = setting(1, "LiDAR scan every n control ticks")

    def __post_init__(self):
        if self.renderer not in ("auto", "egl", "tiny"):
            raise UserError(f"renderer must be auto, egl or tiny, got {self.renderer!r}")
        if not self.control_dt > 0 or not self.max_speed > 0 or not self.max_yaw_rate > 0:
            raise UserError("control_dt, max_speed and max_yaw_rate must be positive")
        if self.perception_every < 1 or self.lidar_every < 1:
            raise UserError("perception_every and lidar_every must be >= 1")


@documented
@dataclass(frozen=True)
class PerceptionSection:
    """The traversability prediction: backbone, head checkpoint, the rules on its pixels, and the
    CPU threads it runs on (docs/ARCHITECTURE.md, "Perception speed")."""
    backbone: str = setting("auto", "auto | embedded | embedded-geo | embedded-inv | dinov2-vits14; auto: DINOv2 "
                                    "when its weights are on this machine, else embedded-geo (ours: the filter bank "
                                    "and a self-supervised surface-orientation net; docs/ARCHITECTURE.md, "
                                    "\"Backbones without DINOv2\")")
    checkpoint: str | None = setting(None, "big-chungus: the head checkpoint (none: the one shipped for the "
                                           "backbone, else one trained on a generated dataset, and says so)")
    familiarity_gate: bool = setting(True, "ours: a pixel the head's reconstruction marks as unlike anything "
                                           "labelled cannot vouch for more than risky ground on the map")
    min_snr: float = setting(MIN_SNR, "ours: pixels darker than this many of the camera's noise std are neither "
                                      "fused into the map nor asked about (the visibility rule, "
                                      "perception/visibility.py; only night worlds have any); 0: off")
    torch_threads: int | None = setting(1, "torch intra-op threads during the episode (none: leave torch's "
                                           "choice); 1 keeps OpenMP's spin-waiting threads off a shared machine")
    workers: int | None = setting(None, "Python threads one image's prediction is split across during the "
                                        "episode (perception/workers.py; bit-identical for any count; 1: one "
                                        "pass); none: min(2, the CPUs this process may use)")
    dinov2_precision: str = setting("auto", "auto | bf16 | fp32: DINOv2's matrix products in bf16 (faster, close "
                                            "to but not bit for bit fp32) or fp32 (the official model bit for "
                                            "bit); auto: bf16 where the CPU has native bf16, else fp32 "
                                            "(docs/ARCHITECTURE.md, \"Perception speed\")")
    dinov2_input: tuple[int, int] = setting((224, 224), "[px] DINOv2's network input H, W (multiples of 14); "
                                                        "(224, 392) keeps the camera's aspect (16x28 patches) at a "
                                                        "higher cost (paper: 224x224; docs/ARCHITECTURE.md, \"Perception "
                                                        "speed\")")
    last_stage: str = setting("auto", "hidden | logit | auto: what the upsampler's last stage carries for the "
                                      "dense traversability; hidden is exact, logit runs the head on the 128x128 "
                                      "stage (close, not exact); auto: logit for DINOv2, hidden for the embedded "
                                      "backbones (docs/ARCHITECTURE.md, \"Perception speed\")")
    evaluate: str = setting("reads", "reads | frame: the prediction evaluated only at the pixels the map and the "
                                     "unfamiliar trigger read (close to the whole frame's, not bit for bit: the "
                                     "episodes differ slightly from those of results/), or over the whole frame "
                                     "every perception tick (the numerics of results/; docs/ARCHITECTURE.md, "
                                     "\"Evaluated where it is read\")")

    def __post_init__(self):
        if self.evaluate not in ("reads", "frame"):
            raise UserError(f"evaluate must be reads or frame, got {self.evaluate!r}")
        if self.backbone not in BACKBONE_CHOICES:
            raise UserError(f"backbone must be one of {', '.join(BACKBONE_CHOICES)}, got {self.backbone!r}")
        if not self.min_snr >= 0:
            raise UserError(f"min_snr must be >= 0, got {self.min_snr!r}")
        if self.torch_threads is not None and self.torch_threads < 1:
            raise UserError(f"torch_threads must be >= 1 or none, got {self.torch_threads!r}")
        if self.workers is not None and self.workers < 1:
            raise UserError(f"workers must be >= 1 (1 = no split) or none, got {self.workers!r}")
        if self.dinov2_precision not in ("auto", "bf16", "fp32"):
            raise UserError(f"dinov2_precision must be auto, bf16 or fp32, got {self.dinov2_precision!r}")
        if any(v < 14 or v % 14 for v in self.dinov2_input):
            raise UserError(f"dinov2_input must be two multiples of 14 (H, W), got {list(self.dinov2_input)}")
        if self.last_stage not in ("auto", "hidden", "logit"):
            raise UserError(f"last_stage must be auto, hidden or logit, got {self.last_stage!r}")

    def backbone_options(self) -> dict:
        """get_backbone's keyword arguments for this section."""
        return {"dinov2_precision": self.dinov2_precision, "dinov2_input": tuple(self.dinov2_input)}


@documented
@dataclass(frozen=True)
class LimitsSection:
    """When an episode ends without reaching its goal: timeout and stuck rule."""
    timeout_s: float | None = setting(None, "[s] of driving; none: 60 + 3 x the shortest feasible route at "
                                            "max_speed (the ground-truth planner's, cost-blind)")
    stuck_time: float = setting(20.0, "[s] the robot is stuck when this much driving ends within stuck_radius of where "
                                      "it began")
    stuck_radius: float = setting(1.0, "[m] the stuck rule's radius")

    def __post_init__(self):
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise UserError(f"timeout_s must be positive or none, got {self.timeout_s!r}")
        if not self.stuck_time > 0 or not self.stuck_radius > 0:
            raise UserError("stuck_time and stuck_radius must be positive")


@documented
@dataclass(frozen=True)
class OutputSection:
    """What the run writes and shows; none of it changes what an episode does."""
    dir: str | None = setting(None, "the episode folder (none: write nothing; `run` names one "
                                    "runs/<time>-<world>-<method>-s<seed>)")
    video: bool = setting(False, "also write episode.mp4 (camera | prediction | map)")
    record_novelty: bool = setting(False, "chungus: also write novelty.npz (every frame's d_new, tau and class "
                                          "token; `chungus-bullet inspect novelty` replays the trigger over it)")
    status: bool = setting(True, "a live status line on stderr")
    show_image: str | None = setting(None, "terminal annotator: also write every prompt as a full-size PNG here "
                                           "(open it in an image viewer, e.g. over SSH)")
    ascii: bool = setting(False, "terminal annotator: plain ASCII drawing (terminals without colour)")
    snapshots: bool = setting(True, "chungus: before every ask and after every label event, save what `run "
                                    "--resume` needs to drive on from there (session/drive/; docs/ARCHITECTURE.md, "
                                    "\"Resume\"); false: a resume starts the drive again")


@documented
@dataclass(frozen=True)
class RunConfig:
    """One run's every setting: what to drive where, and one section per stage (run/config.py)."""
    world: str = setting("lot", "a preset (forest | warehouse | lot | dark_lot) or a world .json")
    task: str | None = setting(None, "a task of the world (none: its first)")
    method: str = setting("chungus", "blind | lidar | chungus | big-chungus | wvn | wvn-5min | gt-vision "
                                     "(ground-truth pixels: an upper bound of the mapping and control, not a method)")
    seed: int = setting(0, "every random stream of the run is split from it (seeding.py)")
    sim: SimSection = setting(SimSection(), "the simulator")
    perception: PerceptionSection = setting(PerceptionSection(), "the traversability prediction")
    hil: HilConfig = setting(HilConfig(), "the human-in-the-loop learner (hil/config.py; paper Sec. III-B, III-C)")
    map: MapConfig = setting(MapConfig(), "the elevation and traversability map (nav/elevation.py; paper Sec. "
                                          "III-D)")
    mppi: MPPIConfig = setting(MPPIConfig(), "the MPPI controller (nav/mppi.py; paper Sec. III-D)")
    wvn: WvnConfig = setting(WvnConfig(), "wvn, wvn-5min: Wild Visual Navigation (wvn/config.py; "
                                          "docs/ARCHITECTURE.md, \"WVN\")")
    limits: LimitsSection = setting(LimitsSection(), "when an episode ends without reaching its goal")
    output: OutputSection = setting(OutputSection(), "what the run writes and shows")

    def __post_init__(self):
        if self.method not in METHODS:
            raise UserError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise UserError(f"seed must be a non-negative integer, got {self.seed!r}")

    def updated(self, values: dict) -> RunConfig:
        """A copy with dotted keys set ({"hil.alpha": 2, "output.dir": "out"}), validated."""
        tree = to_dict(self)
        for key, value in values.items():
            _set(tree, key, value)
        return from_dict(tree)


# the stage configs' DERIVED fields and what a run sets them from
DERIVED_FROM = {"map.bounds": "the world's bounds", "mppi.v_max": "sim.max_speed", "mppi.w_max": "sim.max_yaw_rate",
                "mppi.dt": "sim.control_dt", "mppi.seed": "seed", "hil.seed": "seed",
                "hil.min_snr": "perception.min_snr"}


# ----------------------------------------------------------------------------- dict <-> tree

def _public_fields(cls) -> list[dataclasses.Field]:
    derived = getattr(cls, "DERIVED", ())
    return [f for f in fields(cls) if f.name not in derived]


def to_dict(cfg, none=NONE) -> dict:
    """The tree as plain values (tuples as lists; None as `none`: "none" for TOML, None for JSON)."""
    out = {}
    for f in _public_fields(type(cfg)):
        v = getattr(cfg, f.name)
        if is_dataclass(v):
            out[f.name] = to_dict(v, none)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = none if v is None else v
    return out


def from_dict(data: dict, cls=RunConfig, path: str = ""):
    """Build (and validate) `cls` from a nested dict; missing keys keep their defaults."""
    if not isinstance(data, dict):
        raise UserError(f"config: {path.rstrip('.') or 'the file'} must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in _public_fields(cls)}
    for k in data:
        if f"{path}{k}" in DERIVED_FROM:
            raise UserError(f"config: {path}{k} is set from {DERIVED_FROM[path + k]}, not in a config")
        if k not in known:
            raise UserError(f"config: unknown key {path}{k}" + _did_you_mean(k, known, path))
    kw = {k: _coerce(v, hints[k], f"{path}{k}") for k, v in data.items()}
    try:
        return cls(**kw)
    except UserError as exc:
        where = path.rstrip(".") or "run"
        raise UserError(f"config [{where}]: {exc}") from None


def _did_you_mean(k: str, known: dict, path: str) -> str:
    import difflib

    close = difflib.get_close_matches(k, list(known), n=1)
    if close:
        return f" (did you mean {path}{close[0]}?)"
    return f" (known: {', '.join(path + n for n in known)})"


def _coerce(v, tp, key: str):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if v is None or v == NONE:
            return None
        return _coerce(v, args[0], key)
    if is_dataclass(tp):
        return from_dict(v, tp, key + ".")
    if tp is bool:
        if isinstance(v, bool):
            return v
        raise UserError(f"config: {key} must be true or false, got {v!r}")
    if tp is int:
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        raise UserError(f"config: {key} must be an integer, got {v!r}")
    if tp is float:
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            return float(v)
        raise UserError(f"config: {key} must be a finite number, got {v!r}")
    if tp is str:
        if isinstance(v, str):
            return v
        raise UserError(f"config: {key} must be a string, got {v!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(v, (list, tuple)) and len(v) == len(args):
            return tuple(_coerce(x, a, f"{key}[{i}]") for i, (x, a) in enumerate(zip(v, args)))
        raise UserError(f"config: {key} must be a list of {len(args)} values, got {v!r}")
    raise UserError(f"config: {key} has a type the config files cannot set ({tp})")


def _set(tree: dict, key: str, value) -> None:
    parts = key.split(".")
    node, cls, path = tree, RunConfig, ""
    for p in parts[:-1]:
        known = {f.name: f for f in _public_fields(cls)}
        if p not in known or not is_dataclass(typing.get_type_hints(cls)[p]):
            sections = {k: f for k, f in known.items() if is_dataclass(typing.get_type_hints(cls)[k])}
            raise UserError(f"config: unknown section {path}{p}" + _did_you_mean(p, sections, path))
        cls = typing.get_type_hints(cls)[p]
        node = node.setdefault(p, {})
        path += p + "."
    name = parts[-1]
    known = [f.name for f in _public_fields(cls)]
    if key in DERIVED_FROM:
        raise UserError(f"config: {key} is set from {DERIVED_FROM[key]}, not in a config")
    if name not in known:
        raise UserError(f"config: unknown key {key}" + _did_you_mean(name, dict.fromkeys(known), path))
    if is_dataclass(typing.get_type_hints(cls)[name]):
        raise UserError(f"config: {key} is a section; set one of its keys ({key}.<key>=...)")
    node[name] = value


def _merge(base: dict, new: dict) -> dict:
    out = dict(base)
    for k, v in new.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


# ----------------------------------------------------------------------------- files and overrides

def parse_override(item: str) -> tuple[str, object]:
    """`key=value` -> (key, value): the value read as TOML (2, 0.5, true, "x", [1, 2]), else as
    a bare string (`--set world=forest`)."""
    if "=" not in item:
        raise UserError(f"--set {item}: expected key=value (e.g. --set hil.alpha=2)")
    key, raw = (s.strip() for s in item.split("=", 1))
    if not key:
        raise UserError(f"--set {item}: no key before '='")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def read_toml(path: str | Path) -> dict:
    p = Path(path)
    if not p.is_file():
        raise UserError(f"--config {path}: no such file")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"--config {path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise UserError(f"--config {path}: not a text file") from None


def load_config(path: str | Path | None = None, overrides=(), base: dict | None = None) -> RunConfig:
    """Defaults <- `base` (a dict, e.g. from command-line flags) <- the TOML file <- `overrides`
    ("key=value" strings or (key, value) pairs), validated."""
    tree = to_dict(RunConfig())
    if base:
        tree = _merge(tree, base)
    if path is not None:
        data = read_toml(path)
        from_dict(_merge(to_dict(RunConfig()), data))         # names a bad key of the file itself
        tree = _merge(tree, data)
    for item in overrides:
        key, value = parse_override(item) if isinstance(item, str) else item
        _set(tree, key, value)
    return from_dict(tree)


def flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def diff(cfg: RunConfig, against: RunConfig | None = None) -> dict:
    """Dotted keys whose values differ from `against` (default: the defaults), in tree order."""
    a, b = flatten(to_dict(cfg)), flatten(to_dict(against or RunConfig()))
    return {k: v for k, v in a.items() if b.get(k) != v}


def outcome_record(cfg: RunConfig) -> dict:
    """The resolved tree as JSON values (result.json's `config`)."""
    return to_dict(cfg, none=None)


# ----------------------------------------------------------------------------- TOML out

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _comment(text: str) -> list[str]:
    """`text` as TOML comment lines of at most 100 characters."""
    return textwrap.wrap(text, 100, initial_indent="# ", subsequent_indent="#   ", break_on_hyphens=False)


def to_toml(cfg: RunConfig, comments: bool = True) -> str:
    """The tree as TOML, each key (and each section) with its documentation (field_docs) as a comment."""
    out: list[str] = []

    def section(obj, name: str | None, doc: str = ""):
        cls = type(obj)
        docs = field_docs(cls) if comments else {}
        data = to_dict(obj)
        subs = []
        if name is not None:
            out.extend(["", *_comment(doc), f"[{name}]"])
        for f in _public_fields(cls):
            v = getattr(obj, f.name)
            if is_dataclass(v):
                subs.append((v, f.name if name is None else f"{name}.{f.name}", docs.get(f.name, "")))
                continue
            out.extend(_comment(docs.get(f.name, "")))
            out.append(f"{f.name} = {_toml_value(data[f.name])}")
        for v, n, d in subs:
            section(v, n, d)

    section(cfg, None)
    return "\n".join(out).lstrip("\n") + "\n"


def save_toml(cfg: RunConfig, path: str | Path) -> Path:
    p = Path(path)
    p.write_text(to_toml(cfg))
    return p


__all__ = ["RunConfig", "SimSection", "PerceptionSection", "LimitsSection", "OutputSection", "HilConfig",
           "MapConfig", "MPPIConfig", "WvnConfig", "load_config", "to_toml", "save_toml", "to_dict", "from_dict", "diff",
           "outcome_record", "parse_override", "field_docs"]
