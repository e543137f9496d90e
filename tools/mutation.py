"""Mutation testing of the core algorithm modules (docs/ARCHITECTURE.md, "Conventions"): does the
default test suite notice a small wrong change to the code?

    python tools/mutation.py                       # every module, 8 sampled mutants each (~20 min)
    python tools/mutation.py --modules hil/selection.py,campaign/stats.py --per-module 20
    python tools/mutation.py --list                # the mutation sites, nothing run
    python tools/mutation.py --named               # the bugs of issue 41, each applied alone
    python tools/mutation.py --tests-at 539fa35    # today's mutants against the tests of a commit
    python tools/mutation.py --seed 1 --per-module 5 --out m.json   # another draw, results as JSON

A mutant is one small change to one module, made on its syntax tree (an operator swapped: + -, * /,
< <=, == !=, and or; `not` or a unary minus dropped; a number changed: n -> n + 1, x -> 2 x;
True <-> False; min <-> max, argmin <-> argmax). Type annotations, docstrings, f-strings, error
messages (raise, assert, log calls) and epsilon guards (|x| < 1e-5) are not mutated. Of a module's
sites, `--per-module` are drawn with a generator seeded by `--seed` and the module's name, so a
run is repeatable. Each mutant is written into a scratch copy of the repository (this tree is
never touched) and the module's own test files run on it, the default selection (`-m "not slow"`,
`-x`): a mutant is killed when they fail (or run past 3x the unmutated time plus 20 s), and
survives when they pass. The module's test files are part of the default suite, so a killed
mutant fails the default suite too; a survivor might still be killed by another test folder.

`--named` applies each hand-written bug of NAMED (issue 41's six and MPPI's temperature) alone
and says whether the module's tests catch it.

Not part of CI's default run: about 10-20 s a mutant on two busy cores (hil/loop.py's much more).
Survivors worth knowing (issue 41's run, seed 0, 8 a module) are equivalent mutants: a bound that
never meets its value (`d >= 1.0` when d halves from 40; `z > -60` where the sigmoid clamps anyway;
a continuous Huber weight at its knee), a slice end that is `hc` for every neighbour, a search
window widened past where its distance check rejects, a dataclass default every solve overwrites,
and project_polygon's off-image early-out and overflow clip.
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PKG = "chungus_bullet"

# module (under chungus_bullet/) -> the test files that are its tests (tests/ mirrors the package)
MODULES: dict[str, list[str]] = {
    "perception/head.py": ["tests/perception/test_head.py"],
    "perception/metrics.py": ["tests/perception/test_metrics.py"],
    "perception/novelty.py": ["tests/perception/test_novelty.py"],
    "hil/selection.py": ["tests/hil/test_selection.py"],
    "hil/loop.py": ["tests/hil/test_loop.py"],
    "nav/mppi.py": ["tests/nav/test_mppi.py"],
    "nav/elevation.py": ["tests/nav/test_elevation.py"],
    "wvn/supervision.py": ["tests/wvn/test_supervision.py"],
    "wvn/graph.py": ["tests/wvn/test_graph.py"],
    "campaign/stats.py": ["tests/campaign/test_stats.py"],
    "labels.py": ["tests/test_labels.py"],
}

# issue 41's bugs: (module, exact source text, its replacement, what it is, test files)
NAMED = [
    ("hil/loop.py", "self.index.threshold(self.config.alpha)", "self.index.threshold(1.0)",
     "the HiL threshold ignores hil.alpha", ["tests/hil/test_loop.py"]),
    ("hil/selection.py", "_extreme_pixel(novelty, far if far.any() else mask, highest=False)",
     "_extreme_pixel(novelty, mask, highest=False)",
     "smart-both's lowest pixel from the whole mask, not the far mask", ["tests/hil/test_selection.py"]),
    ("wvn/supervision.py", "KalmanFilter1D(c.kf_process_noise, c.kf_measurement_noise, c.kf_initial_cov)",
     "KalmanFilter1D(c.kf_measurement_noise, c.kf_process_noise, c.kf_initial_cov)",
     "SupervisionGenerator's Kalman Q and R swapped", ["tests/wvn/test_supervision.py"]),
    ("sim/taskcheck.py", "    if not hit.blocked:\n", "    if False:\n",
     "the task check's 'the straight line is clear' rule disabled",
     ["tests/sim/test_taskcheck.py", "tests/sim/test_generate.py"]),
    ("labels.py", "PairLabel(names[i1], x1, y1, names[i2], x2, y2, t)",
     "PairLabel(names[0], x1, y1, names[i2], x2, y2, t)",
     "the CSV reader takes image A for every first pixel", ["tests/test_labels.py"]),
    ("campaign/stats.py", "0.5 * (xs[n // 2 - 1] + xs[n // 2])", "float(xs[n // 2])",
     "an even-count median returns the upper middle", ["tests/campaign/test_stats.py"]),
    ("nav/mppi.py", "np.exp(-(costs - costs.min()) / temperature)", "np.exp(-(costs - costs.min()) * temperature)",
     "MPPI's temperature multiplied instead of divided", ["tests/nav/test_mppi.py"]),
]

BINOP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Mult,
         ast.Pow: ast.Mult, ast.Mod: ast.FloorDiv, ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd}
CMPOP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
         ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
SWAP_NAMES = {"min": "max", "max": "min", "argmin": "argmax", "argmax": "argmin", "minimum": "maximum",
              "maximum": "minimum"}
LOG_CALLS = {"log", "print", "warn", "UserError", "ValueError", "RuntimeError", "AnnotatorError"}


def _skipped(tree: ast.AST) -> set[int]:
    """ids of the nodes never mutated: annotations, docstrings, f-strings, messages."""
    skip: set[int] = set()

    def drop(node):
        if node is not None:
            skip.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Raise, ast.Assert, ast.JoinedStr, ast.Import, ast.ImportFrom)):
            drop(node)
        elif isinstance(node, ast.arg):
            drop(node.annotation)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            drop(node.returns)
        elif isinstance(node, ast.AnnAssign):
            drop(node.annotation)
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in LOG_CALLS:
                drop(node)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant):
                drop(first)
    return skip


def _parents(tree):
    par = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            par[id(child)] = node
    return par


def _replace(parent, old, new):
    for field, value in ast.iter_fields(parent):
        if value is old:
            setattr(parent, field, new)
            return
        if isinstance(value, list):
            for i, v in enumerate(value):
                if v is old:
                    value[i] = new
                    return
    raise RuntimeError("node not found in its parent")


def sites(tree: ast.AST) -> list[tuple[ast.AST, str, object]]:
    """Every mutation of `tree`: (node, kind, apply) in a fixed order; apply(parents) mutates."""
    skip = _skipped(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in BINOP:
            def f(par, n=node):
                n.op = BINOP[type(n.op)]()
            out.append((node, "operator", f))
        elif isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in CMPOP:
                    def f(par, n=node, i=i):
                        n.ops[i] = CMPOP[type(n.ops[i])]()
                    out.append((node, "comparison", f))
        elif isinstance(node, ast.BoolOp):
            def f(par, n=node):
                n.op = ast.Or() if isinstance(n.op, ast.And) else ast.And()
            out.append((node, "boolean", f))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
            def f(par, n=node):
                _replace(par[id(n)], n, n.operand)
            out.append((node, "unary", f))
        elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
            def f(par, n=node):
                n.value = not n.value
            out.append((node, "constant", f))
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            v = node.value
            if isinstance(v, float) and v != 0.0 and abs(v) < 1e-5:
                continue                                   # epsilon guards: not what a test can see
            def f(par, n=node):
                n.value = n.value + 1 if isinstance(n.value, int) else (2.0 * n.value if n.value else 1.0)
            out.append((node, "number", f))
        elif isinstance(node, ast.Name) and node.id in SWAP_NAMES and isinstance(node.ctx, ast.Load):
            def f(par, n=node):
                n.id = SWAP_NAMES[n.id]
            out.append((node, "name", f))
        elif isinstance(node, ast.Attribute) and node.attr in SWAP_NAMES and isinstance(node.ctx, ast.Load):
            def f(par, n=node):
                n.attr = SWAP_NAMES[n.attr]
            out.append((node, "name", f))
    return out


def mutant(src: str, k: int) -> tuple[str, dict]:
    """The module's source with its k-th site mutated, and what changed."""
    tree = ast.parse(src)
    node, kind, apply = sites(tree)[k]
    before = ast.get_source_segment(src, node) or ast.unparse(node)
    apply(_parents(tree))
    after = ast.unparse(node.operand if isinstance(node, ast.UnaryOp) else node)
    info = {"site": k, "line": node.lineno, "kind": kind, "before": " ".join(before.split()),
            "after": " ".join(after.split())}
    return ast.unparse(tree) + "\n", info


def scratch_copy(tests_at: str | None = None) -> Path:
    """A copy of the repository's files (tracked and untracked, not ignored) in a temp folder; with
    `tests_at` (a commit), its tests/ folder as it was at that commit (the score "before")."""
    root = Path(tempfile.mkdtemp(prefix="chungus-mutation-"))
    files = subprocess.run(["git", "-C", str(REPO), "ls-files", "-co", "--exclude-standard", "-z"],
                           capture_output=True, text=True, check=True).stdout.split("\0")
    for rel in filter(None, files):
        src = REPO / rel
        if src.is_file():
            dst = root / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    if tests_at:
        shutil.rmtree(root / "tests")
        tar = subprocess.run(["git", "-C", str(REPO), "archive", tests_at, "tests"], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(root)], input=tar, check=True)
    return root


def run_tests(root: Path, tests: list[str], timeout: float | None) -> tuple[str, float]:
    """('pass' | 'fail' | 'timeout', seconds) of the test files on the scratch copy."""
    tests = [t for t in tests if (root / t).exists()]       # --tests-at: a file added since is absent
    if not tests:
        return "error", 0.0
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-m", "not slow", "-p", "no:cacheprovider",
           "-o", "addopts=", *tests]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    # pytest's exit codes: 0 passed; 1 a test failed, 2 a collection error (a mutant that breaks the
    # import), 3 an internal error: failures; 4 (a test file missing) and 5 (nothing collected) say
    # nothing about the mutant
    res = {0: "pass", 1: "fail", 2: "fail", 3: "fail"}.get(p.returncode, "error")
    if res == "error":
        print(f"  pytest exit {p.returncode}: {p.stdout.strip().splitlines()[-1:] or p.stderr[-200:]}", flush=True)
    return res, time.perf_counter() - t0


def _write(root: Path, module: str, text: str) -> None:
    path = root / PKG / module
    for pyc in (path.parent / "__pycache__").glob(path.stem + ".*.pyc"):
        pyc.unlink()
    path.write_text(text)


def run_named(root: Path) -> list[dict]:
    rows = []
    for module, old, new, what, tests in NAMED:
        src = (REPO / PKG / module).read_text()
        if src.count(old) != 1:
            rows.append({"module": module, "bug": what, "result": "not applicable (text not found once)"})
            print(f"{module:22s} {'n/a':8s} {what}", flush=True)
            continue
        _write(root, module, src.replace(old, new))
        res, secs = run_tests(root, tests, timeout=600)
        _write(root, module, src)
        caught = {"fail": "caught", "timeout": "caught", "pass": "MISSED", "error": "error"}[res]
        rows.append({"module": module, "bug": what, "result": caught, "seconds": round(secs, 1)})
        print(f"{module:22s} {caught:8s} {what} ({secs:.0f} s)", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("--modules", default=",".join(MODULES),
                    help="comma-separated modules under chungus_bullet/ (default: all of MODULES)")
    ap.add_argument("--per-module", type=int, default=8, help="mutants drawn per module (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the draw (default 0)")
    ap.add_argument("--list", action="store_true", help="print the drawn mutants, run nothing")
    ap.add_argument("--named", action="store_true", help="run issue 41's named bugs instead")
    ap.add_argument("--tests-at", metavar="COMMIT", default=None,
                    help="run the tests as they were at COMMIT on today's modules (a score before)")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)

    if args.per_module < 1:
        ap.error(f"--per-module must be >= 1, got {args.per_module}")
    mods = [m.strip() for m in args.modules.split(",") if m.strip()]
    unknown = [m for m in mods if m not in MODULES]
    if unknown:
        ap.error(f"unknown module(s) {unknown}; known: {', '.join(MODULES)}")

    plan = []
    for m in mods:
        src = (REPO / PKG / m).read_text()
        n = len(sites(ast.parse(src)))
        rng = random.Random(f"{args.seed}:{m}")
        ks = sorted(rng.sample(range(n), min(args.per_module, n)))
        plan.append((m, src, n, ks))
    if args.list:
        for m, src, n, ks in plan:
            print(f"{m}: {n} sites, drawn {len(ks)}")
            for k in ks:
                _, info = mutant(src, k)
                print(f"  #{k:<4d} line {info['line']:<4d} {info['kind']:10s} {info['before'][:60]}  ->  {info['after'][:60]}")
        return 0

    if args.tests_at:
        ok = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "-q", args.tests_at + "^{commit}"],
                            capture_output=True).returncode == 0
        if not ok:
            print(f"error: --tests-at: no such commit {args.tests_at!r}", file=sys.stderr)
            return 2
    # a kill (SIGTERM) unwinds like Ctrl-C: the running pytest is stopped and the scratch copy removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    root = scratch_copy(args.tests_at)
    try:
        if args.named:
            rows = run_named(root)
            if args.out:
                args.out.write_text(json.dumps({"named": rows}, indent=1) + "\n")
            return 0 if all(r["result"] == "caught" for r in rows) else 1
        results = {}
        t_all = time.perf_counter()
        for m, src, n, ks in plan:
            tests = MODULES[m]
            base, t_base = run_tests(root, tests, timeout=900)
            if base != "pass":
                print(f"{m}: its tests fail unmutated ({base}); skipped", flush=True)
                results[m] = {"sites": n, "error": f"baseline {base}"}
                continue
            timeout = 3 * t_base + 20
            rows = []
            for k in ks:
                text, info = mutant(src, k)
                _write(root, m, text)
                res, secs = run_tests(root, tests, timeout)
                info["result"] = {"fail": "killed", "timeout": "killed (timeout)", "pass": "survived",
                                  "error": "error"}[res]
                info["seconds"] = round(secs, 1)
                rows.append(info)
                print(f"{m:22s} #{k:<4d} line {info['line']:<4d} {info['result']:16s} "
                      f"{info['before'][:50]} -> {info['after'][:50]}", flush=True)
            _write(root, m, src)
            killed = sum(r["result"].startswith("killed") for r in rows)
            results[m] = {"sites": n, "mutants": len(rows), "killed": killed, "baseline_s": round(t_base, 1),
                          "rows": rows}
        total = sum(r.get("mutants", 0) for r in results.values())
        killed = sum(r.get("killed", 0) for r in results.values())
        print()
        print("| module | sites | mutants | killed | score |")
        print("|---|---:|---:|---:|---:|")
        for m, r in results.items():
            if "mutants" in r:
                print(f"| {m} | {r['sites']} | {r['mutants']} | {r['killed']} | "
                      f"{100 * r['killed'] / max(r['mutants'], 1):.0f} % |")
        print(f"| all | | {total} | {killed} | {100 * killed / max(total, 1):.1f} % |")
        print(f"\n{time.perf_counter() - t_all:.0f} s")
        surv = [(m, x) for m, r in results.items() for x in r.get("rows", []) if x["result"] == "survived"]
        if surv:
            print("\nsurvivors:")
            for m, x in surv:
                print(f"  {m} line {x['line']} ({x['kind']}): {x['before']}  ->  {x['after']}")
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"seed": args.seed, "per_module": args.per_module,
                                            "total": total, "killed": killed, "modules": results}, indent=1) + "\n")
        return 0
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
