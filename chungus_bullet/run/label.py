"""`chungus-bullet label`'s command line: hil/commands.py's run_label with its settings from the
config tree, as `run` has them (the flags below are overrides of it; `--config FILE` and
`--set KEY=VALUE` set any key). Here, not in hil/, because the tree is the run layer's.

    chungus-bullet label worlds/lot.json --annotator oracle --frames 200 --set hil.second_gap=2
    chungus-bullet label my_images/ --every-image --config configs/paper.toml
"""
from __future__ import annotations

from pathlib import Path

from ..hil import commands as hil_commands
from ..hil.asks import counted
from ..hil.selection import STRATEGIES
from .config import load_config

# label's flag -> config key
FLAG_KEYS = {"annotator": "hil.annotator", "selection": "hil.selection", "alpha": "hil.alpha", "metric": "hil.metric",
             "label_noise": "hil.label_noise", "replay_file": "hil.replay_file", "seed": "seed",
             "renderer": "sim.renderer", "threads": "perception.torch_threads", "show_image": "output.show_image",
             "ascii": "output.ascii"}
LABEL_DEFAULTS = {"hil": {"annotator": "terminal"}}     # label's own default: you, in the terminal


def label_config(args):
    """The tree `label` runs with: its defaults <- --config <- the flags <- --set."""
    flags = [(key, getattr(args, name)) for name, key in FLAG_KEYS.items() if getattr(args, name) is not None]
    flags = [("perception.torch_threads", "none") if k == "perception.torch_threads" and v == 0 else (k, v)
             for k, v in flags]                                     # --threads 0: torch's own default
    return load_config(args.config, [*flags, *args.overrides], base=LABEL_DEFAULTS)


def cmd_label(args) -> int:
    s = hil_commands.run_label(args.source, label_config(args), session=args.session, resume=args.resume,
                               frames=args.frames, frame_every=args.frame_every, every_image=args.every_image)
    how = "stopped by the annotator; " if s["quit"] else ""
    what = "images" if Path(s["source"]).is_dir() else "frames"
    bad = f" ({len(s['unreadable'])} unreadable, skipped: {', '.join(s['unreadable'][:3])})" if s["unreadable"] else ""
    print(f"label: {how}{s['frames']} {what}{bad}, asked on {s['pauses']}, {counted(s['images_labelled'], 'image')} / "
          f"{counted(s['labels'], 'label')}; annotation {s['annotation_s']:.1f} s, retrain {s['retrain_s']:.1f} s; "
          f"session {s['session']} (resume with --resume {s['session']}), labels {s['labels_csv']}")
    return 0


def register(subparsers) -> None:
    ap = subparsers.add_parser("label", help="label traversability pairs in the HiL loop (terminal or scripted)",
                               description=hil_commands.__doc__.split("\n\n")[0])
    ap.add_argument("source", nargs="?", metavar="DIR_OR_WORLD",
                    help="image folder, world .json, or world kind (forest|warehouse|lot|dark_lot)")
    ap.add_argument("--annotator", default=None, metavar="WHO",
                    help="who answers: terminal | oracle | replay | package.module:ClassName (default: terminal)")
    ap.add_argument("--selection", choices=STRATEGIES, default=None, help="pixel selection (default: smart)")
    ap.add_argument("--alpha", type=float, default=None, help="novelty threshold mu + alpha*sigma (default: 1)")
    ap.add_argument("--metric", choices=("l2", "cosine"), default=None, help="novelty index metric (default: l2)")
    ap.add_argument("--session", metavar="DIR", default=None, help="new session folder (default: runs/label-<time>)")
    ap.add_argument("--resume", metavar="DIR", default=None,
                    help="continue the session in DIR (with the labelling settings it recorded)")
    ap.add_argument("--show-image", metavar="PATH", default=None,
                    help="also write every prompt as a full-resolution PNG to PATH (view it in an image viewer)")
    ap.add_argument("--ascii", action="store_true", default=None,
                    help="plain ASCII drawing for terminals without colour")
    ap.add_argument("--label-noise", type=float, default=None, help="oracle: probability of a wrong answer")
    ap.add_argument("--replay-file", metavar="FILE", default=None, help="replay: labels.jsonl, session dir or CSV")
    ap.add_argument("--seed", type=int, default=None, help="seed of selection, oracle noise, head and drive")
    ap.add_argument("--frames", type=int, default=None, help="stop after N frames (default: the whole drive)")
    ap.add_argument("--every-image", action="store_true",
                    help="ask about every image, not only the novel ones (labelling a folder of your own)")
    ap.add_argument("--frame-every", type=int, default=5, help="control ticks (0.1 s) between frames (default: 5)")
    ap.add_argument("--renderer", choices=("auto", "egl", "tiny"), default=None, help="simulator renderer")
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: 1; 0 = torch's default)")
    ap.add_argument("--config", default=None, metavar="FILE", help="a TOML config of the tree (hil, seed, sim, "
                                                                  "perception, output are read)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="set one config key, e.g. --set hil.second_gap=2 (repeatable)")
    ap.set_defaults(func=cmd_label)
