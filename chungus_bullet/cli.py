"""`chungus-bullet` console script: a thin argparse layer over the package's functions.

Each stage package contributes its subcommands through a `commands` module exposing
`register(subparsers)`; every subcommand sets `func(args) -> int`.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from .errors import UserError

COMMAND_MODULES = (
    "chungus_bullet.sim.commands",         # worlds generate | preview
    "chungus_bullet.sim.drive",            # drive
    "chungus_bullet.perception.commands",  # dataset make, train, eval hdr | novelty
    "chungus_bullet.run.label",            # label (hil/commands.py run_label)
    "chungus_bullet.run.commands",         # run
    "chungus_bullet.campaign.commands",    # campaign
    "chungus_bullet.inspect.commands",     # inspect novelty | wvn
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="chungus-bullet",
        description="Headless PyBullet simulator for human-in-the-loop traversability learning.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if "CHUNGUS_PERCEPTION_WORKERS" in os.environ:      # read until the count became a config key
        print("warning: CHUNGUS_PERCEPTION_WORKERS is not read any more; use --set perception.workers=N",
              file=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:             # `chungus-bullet ... | head`: the reader went away
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
