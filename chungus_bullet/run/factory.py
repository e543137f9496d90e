"""The method of an episode from its config: the one place a method name becomes objects.

    method, notes, learner = make_method(cfg, spec, out_dir, log)   # learner: CHUNGUS's HilLearner, else None
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from ..errors import UserError
from ..nav.methods import BlindMethod, FixedPredictor, LidarMethod, MethodName, VisionMethod
from ..seeding import SeedTree
from .config import RunConfig
from .predictors import HilPredictor, ModelPredictor
from .snapshot import recorded_config


def resolve_annotator(name: str) -> str:
    """`auto`: terminal when stdin and stdout are terminals, else the scripted oracle."""
    if name != "auto":
        return name
    return "terminal" if sys.stdin.isatty() and sys.stdout.isatty() else "oracle"


def make_method(cfg: RunConfig, spec, out_dir: Path | None, log, resume: str | None = None, annotator=None,
                restore: bool = True):
    """(method, notes, HiL learner or None) for `cfg.method` in the world `spec`; `restore`: a
    resumed session's learner is rebuilt from its labels (False: a drive snapshot replaces it)."""
    seeds = SeedTree(cfg.seed)
    mcfg = replace(cfg.map, bounds=tuple(spec.bounds))
    pc = cfg.perception
    name = MethodName(cfg.method)
    every = cfg.sim.perception_every
    if name is MethodName.BLIND:
        return BlindMethod(mcfg), [], None
    if name is MethodName.LIDAR:
        return LidarMethod(mcfg, cfg.sim.lidar_every), [], None
    if name is MethodName.GT_VISION:
        m = VisionMethod(name, FixedPredictor(lambda frame: frame.traversability), mcfg, every, pc.min_snr)
        return m, ["gt-vision: ground-truth pixels instead of a prediction (diagnostic upper bound)"], None
    if name is MethodName.BIG_CHUNGUS:
        from ..perception.checkpoints import load_big_chungus

        model, note = load_big_chungus(pc.checkpoint, log, pc.backbone, pc.backbone_options(), pc.last_stage)
        model.evaluate = pc.evaluate
        return VisionMethod(name, ModelPredictor(model, pc.familiarity_gate), mcfg, every, pc.min_snr), [note], None
    if name.wvn:
        from ..perception.backbone import get_backbone
        from ..wvn.online import WvnPredictor

        pred = WvnPredictor(cfg.wvn, get_backbone(pc.backbone, **pc.backbone_options()), seeds.int_seed("wvn"))
        return VisionMethod(name, pred, mcfg, every, pc.min_snr), [], None
    if not name.learns_from_a_person:                       # (a name added to MethodName but not here)
        raise UserError(f"method {name.value}: no factory for it")
    return _hil_method(cfg, spec, out_dir, log, resume, annotator, restore, seeds, mcfg)


def _hil_method(cfg: RunConfig, spec, out_dir, log, resume, annotator, restore: bool, seeds: SeedTree, mcfg):
    """CHUNGUS: HiL from no labels (or a resumed session's)."""
    from ..hil.annotators import make_annotator
    from ..hil.loop import HilLearner
    from ..hil.session import SessionStore
    from ..perception.checkpoints import hil_model

    pc = cfg.perception
    hc = replace(cfg.hil, min_snr=pc.min_snr, seed=seeds.int_seed("hil"))
    model = hil_model(seeds.int_seed("perception/head"), pc.backbone, pc.backbone_options(), pc.last_stage)
    model.evaluate = pc.evaluate
    who = resolve_annotator(hc.annotator)
    if annotator is None:
        annotator = make_annotator(who, label_noise=hc.label_noise, seed=seeds.int_seed("annotator"),
                                   replay_file=hc.replay_file, mode="ascii" if cfg.output.ascii else "auto",
                                   show_image=cfg.output.show_image)
    store = None
    if resume:
        store = SessionStore.open(resume, kind="run")
    elif out_dir is not None:
        store = SessionStore.create(out_dir / "session", {
            "source": "run", "world": spec.name, "task": spec.task(cfg.task).name, "method": cfg.method,
            "seed": cfg.seed, "alpha": hc.alpha, "selection": hc.selection, "annotator": who,
            "backbone": model.backbone.name, "run_config": recorded_config(cfg.updated({"hil.annotator": who}))})
    learner = HilLearner(model, annotator, hc, store=store, log=None)   # the episode logs each pause
    notes = []
    if resume and restore:
        n = learner.restore()
        notes.append(f"resumed session {resume} with {n} labelled images")
        log(f"resumed {resume}: {n} labelled images, {len(learner.labels)} labels")
    record = cfg.output.record_novelty and out_dir is not None
    predictor = HilPredictor(learner, hc.max_images, pc.familiarity_gate, record_novelty=record)
    return VisionMethod(MethodName.CHUNGUS, predictor, mcfg, cfg.sim.perception_every, pc.min_snr), notes, learner
