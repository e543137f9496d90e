"""`chungus-bullet inspect novelty|wvn`.

    chungus-bullet inspect novelty runs/nov                 # replay the novelty trigger over novelty.npz
    chungus-bullet inspect wvn lot --seed 0 -o wvn.png      # WVN after its demonstration, per distance band
"""
from __future__ import annotations

from ..errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser("inspect", help="diagnostics: replay the novelty trigger, WVN after its demonstration")
    sub = p.add_subparsers(dest="inspect_command", metavar="WHAT")
    nv = sub.add_parser(
        "novelty", help="replay the novelty trigger over the novelty.npz episodes wrote",
        description="Replay the novelty trigger (perception.novelty.replay) over the frames an episode run with "
                    "--set output.record_novelty=true recorded: check that it gives back the episode's own asks, "
                    "then print how many images variants of the trigger would have asked on the same frames "
                    "(alpha, the cosine index, the second image asked later, every second frame). The frames stay "
                    "fixed: it cannot say where the robot would have driven. Exit 1 when an episode replays to "
                    "other asks than it made.")
    nv.add_argument("paths", nargs="+", metavar="PATH",
                    help="a novelty.npz, an episode folder with one, or a folder to search below (a campaign)")
    nv.set_defaults(func=_cmd_novelty)
    wv = sub.add_parser(
        "wvn", help="WVN's traversability after its demonstration in a world, per distance band, with a picture",
        description="Run the WVN (5 min) demonstration in WORLD with WVN learning online, then print per class "
                    "and per distance band WVN's mean traversability and confidence and the share of free ground "
                    "and of solid objects below the controller's lethal 0.2, and draw the mission frame with the "
                    "most footprint labels: the labels, WVN's traversability and confidence, Big CHUNGUS's, the "
                    "ground truth.")
    wv.add_argument("world", metavar="WORLD", help="preset (forest | warehouse | lot | dark_lot) or a world .json file")
    wv.add_argument("--seed", type=int, default=0, help="seed of the demonstration (default 0)")
    wv.add_argument("--demo-s", type=float, default=None, help="demonstration time [s] (default: wvn.demo_s, 300)")
    wv.add_argument("-o", "--out", default="wvn.png", metavar="PNG", help="picture to write (default wvn.png)")
    wv.set_defaults(func=_cmd_wvn)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _cmd_novelty(args) -> int:
    from .novelty import novelty_report

    return novelty_report(args.paths)


def _cmd_wvn(args) -> int:
    from .wvn import wvn_report

    if args.demo_s is not None and not args.demo_s > 0:
        raise UserError(f"--demo-s must be > 0 seconds, got {args.demo_s:g}")
    wvn_report(args.world, args.seed, args.demo_s, args.out)
    return 0
