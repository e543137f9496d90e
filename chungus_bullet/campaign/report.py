"""The tables and the figure of a campaign, rebuilt from its results.jsonl alone (`--report`).

Every success rate comes with its 95% Wilson interval; medians are over successes as in the paper
(time = driving + labelling + retraining; labelling in parentheses); images are the median over
every episode of the row. The paper's numbers stand beside ours.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

from . import paper
from .stats import median, sign_test, wilson


def _cell_stats(rs: list[dict]) -> dict:
    good = [r for r in rs if r.get("error") is None]
    ok = [r for r in good if r.get("success")]
    lo, hi = wilson(len(ok), len(good))
    fails: dict[str, int] = {}
    for r in good:
        if not r.get("success"):
            key = r.get("failure_reason") or r.get("outcome") or "?"
            fails[key] = fails.get(key, 0) + 1
    return {"n": len(good), "successes": len(ok), "errors": len(rs) - len(good), "rate": len(ok) / len(good) if good else None,
            "ci": (lo, hi), "time": median(r["elapsed_s"] for r in ok), "labelling": median(r["labelling_time_s"] for r in ok),
            "images": median(r.get("images_annotated") for r in good), "failures": fails,
            "rtf": median(r.get("real_time_factor") for r in good)}


def _fmt_rate(s: dict) -> str:
    if not s["n"]:
        return "-" + (f" ({s['errors']} errors)" if s["errors"] else "")
    lo, hi = s["ci"]
    text = f"{s['successes']}/{s['n']} [{100 * lo:.0f}-{100 * hi:.0f}%]"
    return text + (f" +{s['errors']} err" if s["errors"] else "")


def _num(x, fmt="{:.1f}") -> str:
    return "-" if x is None or x != x else fmt.format(x)


def group(rows: dict[str, dict]) -> dict[tuple[str, str, str], list[dict]]:
    """(row, world, task) -> its episode rows."""
    out: dict = {}
    for r in rows.values():
        if r.get("kind") == "episode":
            out.setdefault((r["row"], r["world"], r["task"]), []).append(r)
    return out


def column_name(world: str, task: str) -> str:
    """A table column: the paper's task name, and the world file's name when it is not a preset
    (two fresh worlds of one kind then read apart)."""
    name = paper.TASK_NAMES.get(task, task)
    stem = Path(world).stem
    return f"{name} ({stem})" if str(world).endswith(".json") and stem != task else name


def navigation_table(rows: dict[str, dict], row_order, tasks) -> tuple[str, list[dict]]:
    """Table I: a row per method, a column per task; ours, then the paper's below it."""
    g = group(rows)
    head = "| method | " + " | ".join(column_name(w, t) for w, t in tasks) + " |"
    lines = [head, "|---|" + "---|" * len(tasks)]
    records = []
    for label in row_order:
        cells = []
        for world, task in tasks:
            s = _cell_stats(g.get((label, world, task), []))
            cell = _fmt_rate(s)
            if s["successes"]:
                cell += f", {_num(s['time'])} s"
                if label.startswith("CHUNGUS"):
                    cell += f" ({_num(s['labelling'])}), {_num(s['images'], '{:g}')} img"
            cells.append(cell)
            records.append({"table": "navigation", "row": label, "world": world, "task": task, **_flat(s),
                            **_paper_nav(label, task)})
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        ref = paper.NAVIGATION.get(label)
        if ref:
            pc = []
            for _, task in tasks:
                rate, t, lab = ref.get(task, (None, None, None))
                pc.append("-" if rate is None else f"{rate} %" + (f", {t} s" if t else "") + (f" ({lab})" if lab else ""))
            lines.append("| *paper* | " + " | ".join(pc) + " |")
    return "\n".join(lines), records


def ablation_table(rows: dict[str, dict], row_order, tasks) -> tuple[str, list[dict]]:
    """Table III: per task and labelling method: success, median images, median time; the paper's beside."""
    g = group(rows)
    lines = ["| task | labelling method | success | median images | median time s | paper: success, images, time |",
             "|---|---|---|---|---|---|"]
    records = []
    for world, task in tasks:
        for label in row_order:
            s = _cell_stats(g.get((label, world, task), []))
            ref = paper.ABLATION.get(task, {}).get(label)
            ptxt = "-" if ref is None else f"{ref[0]} %, {ref[1]:g}, {ref[2]} s"
            lines.append(f"| {column_name(world, task)} | {label} | {_fmt_rate(s)} | {_num(s['images'], '{:g}')} | "
                         f"{_num(s['time'])} | {ptxt} |")
            records.append({"table": "ablation", "row": label, "world": world, "task": task, **_flat(s),
                            "paper_rate": None if ref is None else ref[0], "paper_images": None if ref is None else ref[1],
                            "paper_time": None if ref is None else ref[2]})
    return "\n".join(lines), records


def _flat(s: dict) -> dict:
    return {"n": s["n"], "successes": s["successes"], "errors": s["errors"], "rate": s["rate"], "ci_lo": s["ci"][0],
            "ci_hi": s["ci"][1], "median_time_s": s["time"], "median_labelling_s": s["labelling"],
            "median_images": s["images"], "median_rtf": s["rtf"],
            "failures": "; ".join(f"{k} x{v}" for k, v in sorted(s["failures"].items(), key=lambda kv: -kv[1]))}


def _paper_nav(label: str, task: str) -> dict:
    rate, t, lab = paper.NAVIGATION.get(label, {}).get(task, (None, None, None))
    return {"paper_rate": rate, "paper_time": t, "paper_labelling": lab}


def to_csv(records: list[dict]) -> str:
    if not records:
        return ""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(records[0]))
    w.writeheader()
    w.writerows(records)
    return buf.getvalue()


def environments(rows: dict[str, dict]) -> list[str]:
    return sorted({r.get("environment") or "not recorded" for r in rows.values() if r.get("kind") == "episode"})


def code_versions(rows: dict[str, dict]) -> dict[str, int]:
    """Episodes per code version (provenance.code_version), most first."""
    n: dict[str, int] = {}
    for r in rows.values():
        if r.get("kind") == "episode":
            c = r.get("code") or "not recorded"
            n[c] = n.get(c, 0) + 1
    return dict(sorted(n.items(), key=lambda kv: (-kv[1], kv[0])))


def figure(records: list[dict], path: Path, title: str) -> Path | None:
    """Success per method per task, ours (bars, 95% Wilson interval) beside the paper's (dots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    recs = [r for r in records if r["n"]]
    if not recs:
        return None
    cols = list(dict.fromkeys((r["world"], r["task"]) for r in recs))
    labels = list(dict.fromkeys(r["row"] for r in recs))
    width = 0.8 / len(labels)
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(cols) + 2), 3.6), dpi=120)
    for i, label in enumerate(labels):
        xs, ys, lo, hi, px, py = [], [], [], [], [], []
        for j, col in enumerate(cols):
            r = next((r for r in recs if r["row"] == label and (r["world"], r["task"]) == col), None)
            if r is None:
                continue
            x = j - 0.4 + width * (i + 0.5)
            xs.append(x)
            ys.append(100 * r["rate"])
            lo.append(max(0.0, 100 * (r["rate"] - r["ci_lo"])))
            hi.append(max(0.0, 100 * (r["ci_hi"] - r["rate"])))
            if r.get("paper_rate") is not None:
                px.append(x)
                py.append(r["paper_rate"])
        bars = ax.bar(xs, ys, width * 0.9, yerr=[lo, hi], capsize=2, label=label)
        if px:
            ax.plot(px, py, "o", color="black", markersize=4, markerfacecolor=bars.patches[0].get_facecolor())
    ax.plot([], [], "o", color="black", markersize=4, label="paper")
    ax.set_xticks(np.arange(len(cols)), [column_name(w, t).replace(" (", "\n(") for w, t in cols], fontsize=8)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    two_lines = any("(" in column_name(w, t) for w, t in cols)        # tick labels with the world's name
    ax.legend(fontsize=7, ncol=min(4, len(labels) + 1), loc="upper center",
              bbox_to_anchor=(0.5, -0.2 if two_lines else -0.12))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def compare(a: dict[str, dict], b: dict[str, dict], name_a: str, name_b: str) -> str:
    """Pair two campaigns' episodes on (row, world, task, seed): wins, losses, ties and the exact
    sign-test p-value per (row, task) and over all."""
    def index(rows):
        return {(r["row"], r["world"], r["task"], r["seed"]): bool(r.get("success"))
                for r in rows.values() if r.get("kind") == "episode" and r.get("error") is None}
    ia, ib = index(a), index(b)
    pairs = sorted(set(ia) & set(ib))
    if not pairs:
        return f"no episodes in common between {name_a} and {name_b} (same row, task and seed)"
    lines = [f"{name_a} (A) against {name_b} (B), paired on the same seeds", "",
             "| row | task | pairs | A only | B only | both / neither | sign test p | reading |",
             "|---|---|---|---|---|---|---|---|"]
    cells: dict = {}
    for key in pairs:
        cells.setdefault(key[:3], []).append((ia[key], ib[key]))
    tot_w = tot_l = 0
    for (row, _world, task), ab in cells.items():
        w = sum(1 for x, y in ab if x and not y)
        l_ = sum(1 for x, y in ab if y and not x)
        tot_w, tot_l = tot_w + w, tot_l + l_
        p = sign_test(w, l_)
        lines.append(f"| {row} | {task} | {len(ab)} | {w} | {l_} | {len(ab) - w - l_} | {p:.3f} | "
                     f"{'A better' if p < 0.05 and w > l_ else 'B better' if p < 0.05 else 'within noise'} |")
    p = sign_test(tot_w, tot_l)
    lines.append(f"| all | | {len(pairs)} | {tot_w} | {tot_l} | {len(pairs) - tot_w - tot_l} | {p:.3f} | "
                 f"{'A better' if p < 0.05 and tot_w > tot_l else 'B better' if p < 0.05 else 'within noise'} |")
    return "\n".join(lines)
