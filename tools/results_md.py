"""Rebuild the generated blocks of docs/RESULTS.md from the committed campaign results.

    .venv/bin/python tools/results_md.py           # rewrite the blocks in place
    .venv/bin/python tools/results_md.py --check   # exit 1 if a block is out of date

A block is the lines between `<!-- include results/NAME/FILE.md -->` and `<!-- end include -->`;
it becomes that file's text (tools/snapshot_campaign.sh runs this after copying a campaign).
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- include (\S+) -->\n)(.*?)(<!-- end include -->)", re.S)


def rebuild(text: str, root: Path = REPO) -> str:
    def fill(m):
        src = root / m.group(2)
        body = src.read_text().rstrip("\n") + "\n" if src.is_file() else f"({m.group(2)} is not there yet)\n"
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(fill, text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--file", default=str(REPO / "docs" / "RESULTS.md"))
    args = ap.parse_args(argv)
    p = Path(args.file)
    old = p.read_text()
    new = rebuild(old)
    if args.check:
        if new != old:
            print(f"{p}: generated blocks are out of date; run tools/results_md.py", file=sys.stderr)
            return 1
        return 0
    if new != old:
        p.write_text(new)
        print(f"rewrote the generated blocks of {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
