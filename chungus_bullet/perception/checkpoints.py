"""Heads on disk: the HiL head of a fresh session, the Big CHUNGUS checkpoint (shipped, cached or
trained on demand) and an episode folder's own head.

    model = hil_model(seed, "auto")                         # no labels yet
    model, note = load_big_chungus(None, log=print)          # the head shipped for the backbone
    result, spec, model = episode_head("runs/lot-chungus")   # the head the robot had at the end
"""
from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from ..errors import UserError
from ..seeding import SeedTree

ASSETS = Path(__file__).resolve().parents[2] / "assets"


def hil_model(seed: int, backbone: str = "auto", backbone_options: dict | None = None, last_stage: str = "auto"):
    """A fresh model (no labels) for a HiL session; backbone "auto": DINOv2 if its weights are
    on this machine, else embedded-geo; `backbone_options`: get_backbone's keyword arguments."""
    from .backbone import get_backbone
    from .head import HIL_HEAD_CONFIG
    from .model import TraversabilityModel

    return TraversabilityModel(get_backbone(backbone, **(backbone_options or {})), HIL_HEAD_CONFIG, seed=seed,
                               last_stage=last_stage)


def default_checkpoint_path(backbone: str = "embedded") -> Path:
    """Where a Big CHUNGUS head trained on demand is cached ($CHUNGUS_CACHE)."""
    name = "big_chungus.pt" if backbone == "embedded" else f"big_chungus_{backbone}.pt"
    return Path(os.environ.get("CHUNGUS_CACHE", Path.home() / ".cache" / "chungus-bullet")) / name


def shipped_checkpoint_path(backbone: str = "embedded") -> Path:
    """The Big CHUNGUS head shipped with the repository for a backbone (embedded, embedded-geo and
    embedded-inv: trained by `train --steps 2000 --lr 0.005` on a 4858-image dataset from fresh seeds; the
    validation HDR is in docs/RESULTS.md)."""
    return ASSETS / "big_chungus" / f"big_chungus_{backbone}.pt"


def load_big_chungus(checkpoint: str | None, log: Callable[[str], None] = print, backbone: str = "auto",
                     backbone_options: dict | None = None, last_stage: str = "auto"):
    """(model, note): the checkpoint given; with none, the one shipped for the backbone, else a
    cached one, else one trained once on a dataset generated from the preset worlds (and cached);
    the note says which. `backbone_options`: get_backbone's keyword arguments (a checkpoint's
    own backbone is rebuilt from what it recorded)."""
    model, note = _load_big_chungus(checkpoint, log, backbone, backbone_options or {})
    model.last_stage = last_stage
    return model, note


def _load_big_chungus(checkpoint, log, backbone, backbone_options):
    from .model import TraversabilityModel

    if checkpoint:
        if not Path(checkpoint).is_file():
            raise UserError(f"checkpoint {checkpoint}: no such file")
        return TraversabilityModel.load(checkpoint), f"loaded checkpoint {checkpoint}"
    from .backbone import get_backbone

    bb = get_backbone(backbone, **backbone_options)
    shipped = shipped_checkpoint_path(bb.name)
    if shipped.is_file():
        log(f"big-chungus: no checkpoint given; loading the shipped default {shipped} "
            f"(trained offline on 4858 images, {bb.name} backbone)")
        return (TraversabilityModel.load(shipped, backbone=bb),
                f"no checkpoint given; used the shipped default {shipped}")
    log(f"big-chungus: no shipped checkpoint for the {bb.name!r} backbone")
    path = default_checkpoint_path(bb.name)
    if path.is_file():
        log(f"big-chungus: no checkpoint given; using the cached default {path}")
        return TraversabilityModel.load(path), f"no checkpoint given; used cached default {path}"
    log(f"big-chungus: no checkpoint given; generating a dataset from the preset worlds and "
        f"training one (cached at {path})")
    from .big_chungus import train_big_chungus

    train_big_chungus(path, seed=0, log=log, backbone=bb.name)
    return TraversabilityModel.load(path), f"no checkpoint given; trained a default on a generated dataset ({path})"


def episode_head(run: str | os.PathLike, world=None):
    """(result dict, WorldSpec, model) of an episode folder (`run` or `campaign` output): the
    session's head retrained from its feature cache - all its labels, the head the robot had at
    the end (retraining is seeded and deterministic). `world`: a WorldSpec, a preset or a world
    .json (default: the one result.json names; a generated world's file must be given). For the
    diagnosis tools (git history; tools/diag_*.py until issue 37's stop)."""
    from ..sim.presets import resolve_world
    from .cache import FeatureCache

    run = Path(run)
    if not (run / "result.json").is_file() or not (run / "session" / "features.npz").is_file():
        raise UserError(f"{run}: not a CHUNGUS episode folder (needs result.json and session/features.npz)")
    res = json.loads((run / "result.json").read_text())
    spec = world if hasattr(world, "task") else resolve_world(world or res["world"])
    if spec.name != res["world"]:
        raise UserError(f"{run}: the episode ran in world {res['world']!r}, not {spec.name!r}")
    # the episode's own head seed (run/episode.py), so the retrained head is the robot's, bit for bit
    model = hil_model(SeedTree(int(res.get("seed", 0))).int_seed("perception/head"), res.get("backbone") or "auto")
    model.retrain(FeatureCache.load(run / "session" / "features.npz"))
    return res, spec, model
