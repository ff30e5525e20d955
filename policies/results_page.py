"""The front page of the results: ``docs/results.md`` and its figures, regenerated from the small summary files
under ``docs/results/`` (``python -m policies.report``), so every number traces to a file and a command.

Summaries (``docs/results/tables/*.json``), one per table of a study::

    {"table": "study1-table5", "order": 50, "study": "ma2023", "title": "...", "what": "...",
     "columns": ["HLRelocate-v1", ...],
     "study_rows": [{"method": "...", "cells": ["70%", ...]}],
     "rows": [{"method": "...", "checkpoint": "predictive", "command": "python -m ...", "seeds": "1000-1029",
               "source": "docs/notebook/planning.md, round 9", "flag": "optional caveat",
               "cells": [{"successes": 20, "episodes": 20, "note": "3.5 it"}, {"mean": 31.4, "se": 0.6}, {"text": "not run"}]}],
     "deviations": ["..."], "notes": ["..."]}

A cell may also name a committed result file instead of holding numbers: ``{"file": "bc/x.json", "key": "success"}``
takes ``successes`` and ``episodes`` from a ``policies.evaluate`` summary (``"key": "first_pick"``: the episodes whose
first pick held the task's object), ``{"file": "prediction/x.json", "key":
"psnr_last"}`` (or ``"per_stage.move.ssim"``) the mean, standard error and interval of a ``policies.eval_prediction``
output. A rate cell (``successes`` of ``episodes``) is printed with its Wilson 95% interval, computed here; a measured
mean with its standard error (and ``ci95`` when the summary holds one). ``docs/results/studies.json`` cites the
studies; ``docs/results/prediction/*.json`` (``policies.eval_prediction`` outputs) give the per-frame figure;
``docs/results/training/*.jsonl`` (trainers' ``metrics.jsonl``) the training curves.

Two more cell forms read several files: ``{"pool": ["a.json", "b.json"]}`` adds the episodes of evaluations of
disjoint seed ranges (one cell measured in two runs; its ``note_from`` is the runs' mean weighted by episodes),
``{"per_seed": ["s0.json", "s1.json", "s2.json"]}`` prints one evaluation per training seed and their median (its
rate is the median seed's, for the figure).

The page shows, per table, the rows marked ``"front": true`` (all rows where none is) with their commands and the
table's ``summary`` (a table marked ``"front": false``: its summary and a link); every row, its caveat (``flag``)
and the table's ``notes`` are on the table's own page, ``docs/results/details/<summary file>.md``, which the front
page links.
"""

from __future__ import annotations

import glob
import json
import os

from policies.stats import wilson

TABLE_KEYS = ("table", "order", "study", "title", "columns", "study_rows", "rows")
ROW_KEYS = ("method", "cells", "command", "source")


class SummaryError(ValueError):
    """A summary file that is missing a field or holds a malformed one (the file is named)."""


def _need(d: dict, keys, where: str) -> None:
    missing = [k for k in keys if k not in d]
    if missing:
        raise SummaryError(f"{where}: missing field(s) {', '.join(missing)}")


def load_tables(root: str) -> list[dict]:
    paths = sorted(glob.glob(os.path.join(root, "tables", "*.json")))
    if not paths:
        raise SummaryError(f"{root}/tables: no summary files (*.json)")
    tables = []
    for p in paths:
        try:
            t = json.load(open(p))
        except json.JSONDecodeError as e:
            raise SummaryError(f"{p}: not JSON ({e})") from e
        _need(t, TABLE_KEYS, p)
        for i, r in enumerate(t["rows"]):
            _need(r, ROW_KEYS, f"{p} row {i} ({r.get('method', '?')})")
            if len(r["cells"]) != len(t["columns"]):
                raise SummaryError(f"{p} row {i} ({r['method']}): {len(r['cells'])} cells for {len(t['columns'])} columns")
            for j, c in enumerate(r["cells"]):
                if not isinstance(c, dict) or not (
                    {"successes", "episodes"} <= set(c) or {"mean", "text", "file", "pool", "per_seed"} & set(c)
                ):
                    raise SummaryError(
                        f"{p} row {i} ({r['method']}) cell {j}: needs successes+episodes, mean, text, file, pool or per_seed"
                    )
            r["cells"] = [_resolve(c, root, f"{p} row {i} ({r['method']}) cell {j}") for j, c in enumerate(r["cells"])]
        t["_path"] = p
        tables.append(t)
    return sorted(tables, key=lambda t: t["order"])


def _resolve(c: dict, root: str, where: str) -> dict:
    """A cell that names a result file, filled from it (the other cells unchanged)."""
    if "pool" in c or "per_seed" in c:
        return _resolve_many(c, root, where)
    if "file" not in c:
        if "note_from" in c:
            raise SummaryError(f"{where}: note_from reads a result file, and the cell names none")
        return c
    path, d = _load_result(root, c["file"], where)
    key = c.get("key", "success")
    out = {k: v for k, v in c.items() if k not in ("file", "key", "note_from")}
    if "note_from" in c:  # a number of the same summary printed beside the cell, e.g. the planner's CEM iterations
        out["note"] = _note(c, [(path, d)], where)
    if key == "success":
        _need_rate(d, path)
        out.update(successes=d["successes"], episodes=d["episodes"])
        return out
    if key == "first_pick":  # the episodes whose first pick held the task's object to the place
        if d.get("first_pick_success_rate") is None or "episodes" not in d:
            raise SummaryError(f"{path}: no first_pick_success_rate (not a policies.evaluate summary of a picking policy)")
        out.update(successes=round(d["first_pick_success_rate"] * d["episodes"]), episodes=d["episodes"])
        return out
    v = d
    for part in key.split("."):
        if not isinstance(v, dict) or part not in v:
            raise SummaryError(f"{path}: no field {key!r} ({where})")
        v = v[part]
    if not isinstance(v, dict) or v.get("mean") is None:
        raise SummaryError(f"{path}: field {key!r} holds no mean ({where})")
    out.update(mean=v["mean"], se=v.get("se"), ci95=v.get("ci95"))
    return out


def _note(c: dict, results: list[tuple[str, dict]], where: str) -> str:
    """``note_from: [field, format]``: that field of the cell's summary, or of its pooled summaries their mean
    weighted by episodes (a per-episode average such as ``avg_decisions`` stays one)."""
    if "note" in c:
        raise SummaryError(f"{where}: a cell takes a note or note_from, not both")
    field, fmt = c["note_from"]
    for path, d in results:
        if d.get(field) is None:
            raise SummaryError(f"{path}: no field {field!r} for the cell's note ({where})")
    if len(results) == 1:
        return fmt.format(results[0][1][field])
    return fmt.format(sum(d[field] * d["episodes"] for _, d in results) / sum(d["episodes"] for _, d in results))


def _load_result(root: str, name: str, where: str) -> tuple[str, dict]:
    """A committed result file named by a cell: its path and contents (an error naming the cell if it is missing)."""
    path = os.path.join(root, name)
    if not os.path.exists(path):
        raise SummaryError(f"{where}: no file {path}")
    return path, json.load(open(path))


def _need_rate(d: dict, path: str) -> None:
    if "successes" not in d or "episodes" not in d:
        raise SummaryError(f"{path}: missing successes/episodes (not a policies.evaluate summary)")


def _evaluation(root: str, name: str, where: str) -> dict:
    path, d = _load_result(root, name, where)
    _need_rate(d, path)
    return d


def _resolve_many(c: dict, root: str, where: str) -> dict:
    """``pool``: one rate from evaluations of disjoint seeds; ``per_seed``: one evaluation per training seed."""
    kind = "pool" if "pool" in c else "per_seed"
    names = c[kind]
    if not isinstance(names, list) or len(names) < 2:
        raise SummaryError(f"{where}: {kind} needs a list of at least two result files")
    runs = [_evaluation(root, n, where) for n in names]
    out = {k: v for k, v in c.items() if k not in (kind, "note_from")}
    if kind == "pool":
        seen: dict[int, str] = {}
        for n, d in zip(names, runs):
            for sd in d.get("seeds") or []:
                if sd in seen:
                    raise SummaryError(f"{where}: seed {sd} is in both {seen[sd]} and {n}; pooled runs need disjoint seeds")
                seen[sd] = n
        out.update(successes=sum(d["successes"] for d in runs), episodes=sum(d["episodes"] for d in runs))
        if "note_from" in c:
            out["note"] = _note(c, [(os.path.join(root, n), d) for n, d in zip(names, runs)], where)
        return out
    if "note_from" in c:
        raise SummaryError(f"{where}: note_from is for one file or a pool, not per_seed cells")
    rates = [(d["successes"], d["episodes"]) for d in runs]
    mid = sorted(rates, key=lambda kn: kn[0] / kn[1])[(len(rates) - 1) // 2]
    out.update(successes=mid[0], episodes=mid[1], per_seed=rates)
    return out


def cell_text(c: dict) -> str:
    if "per_seed" in c:  # the median training seed with its interval, then every seed
        k, n = int(c["successes"]), int(c["episodes"])
        lo, hi = wilson(k, n)
        each = " / ".join(f"{100 * a / b:.0f}" for a, b in c["per_seed"])
        label = "median" if len(c["per_seed"]) % 2 else "lower median"  # an even count: the lower of the middle two
        s = f"{label} {100 * k / n:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}] of {len(c['per_seed'])} training seeds ({each}%)"
    elif "successes" in c:
        k, n = int(c["successes"]), int(c["episodes"])
        lo, hi = wilson(k, n)
        s = f"{100 * k / n:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}] ({k}/{n})" if n else "n/a"
    elif "mean" in c:
        digits = int(c.get("digits", 2))
        s = f"{c['mean']:.{digits}f}"
        if c.get("se") is not None:
            s += f" ± {c['se']:.{digits}f}"
        if c.get("ci95"):
            s += f" [{c['ci95'][0]:.{digits}f}, {c['ci95'][1]:.{digits}f}]"
    else:
        s = str(c["text"])
    if c.get("note"):
        s += f", {c['note']}"
    return s


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def front_rows(t: dict) -> list[dict]:
    """The rows the front page shows: those marked ``front`` (every row where none is)."""
    return [r for r in t["rows"] if r.get("front")] or t["rows"]


def details_path(t: dict, root: str) -> str:
    """The table's own page: ``ROOT/details/<summary file's name>.md``."""
    return os.path.join(root, "details", os.path.splitext(os.path.basename(t["_path"]))[0] + ".md")


def _grid(t: dict, rows: list[dict]) -> list[str]:
    cols = ["", *t["columns"]]
    out = [_row(cols), "|" + "---|" * len(cols)]
    for r in t["study_rows"]:
        out.append(_row([f"study: {r['method']}", *r["cells"]]))
    for r in rows:
        name = f"**ours: {r['method']}**" + (f" (`{r['checkpoint']}`)" if r.get("checkpoint") else "")
        out.append(_row([name, *(cell_text(c) for c in r["cells"])]))
    return out


def _commands(rows: list[dict], flags: bool) -> list[str]:
    out = []
    for i, r in enumerate(rows, 1):
        seeds = f"; seeds {r['seeds']}" if r.get("seeds") else ""
        if flags:
            flag = f" **Caveat:** {r['flag']}" if r.get("flag") else ""
        else:
            flag = " Caveat on the table's page." if r.get("flag") else ""
        out.append(f"{i}. {r['method']}: `{r['command']}` ({r['source']}{seeds}).{flag}")
    return out


def render_table(t: dict, rel: str, front: bool = False, root: str | None = None) -> list[str]:
    """The table as markdown, links relative to the folder ``rel``. ``front``: only ``front_rows``, each command
    without its caveat, the table's ``summary`` and a link to its own page (under ``root``); otherwise every row,
    caveat and note."""
    out = [f"### {t['title']}", ""]
    summary = os.path.relpath(t["_path"], rel)
    if front and t.get("front") is False:  # a table kept for the record: its summary and a link
        link = os.path.relpath(details_path(t, root), rel)
        return out + [f"{t.get('summary', '')} Its rows: [{os.path.basename(link)}]({link}).".strip(), ""]
    if t.get("what"):
        out += [t["what"], ""]
    rows = front_rows(t) if front else t["rows"]
    out += _grid(t, rows) + [""] + _commands(rows, flags=not front)
    if front:
        dev = ("Deviations from the study: " + "; ".join(t["deviations"]) + ". ") if t.get("deviations") else ""
        link = os.path.relpath(details_path(t, root), rel)
        more = len(t["rows"]) - len(rows)
        what = f"{len(t['rows'])} rows ({more} not shown here)" if more else "the rows"
        tail = f"All {what}, their caveats and notes: [{os.path.basename(link)}]({link}); summary [`{summary}`]({summary})."
        out += ["", " ".join(x for x in (t.get("summary", ""), dev, tail) if x), ""]
        return out
    for n in t.get("notes", []):
        out += ["", n]
    if t.get("deviations"):
        out += ["", "Deviations from the study: " + "; ".join(t["deviations"]) + "."]
    out += ["", f"Summary: [`{summary}`]({summary})", ""]
    return out


def render_details(root: str, page: str) -> dict[str, str]:
    """Each table's own page (every row with its caveat, the notes), keyed by path."""
    pages = {}
    for t in load_tables(root):
        path = details_path(t, root)
        d = os.path.dirname(path)
        back = os.path.relpath(page, d)
        body = render_table(t, d)
        head = [
            f"# {t['title']}",
            "",
            f"<!-- generated by `python -m policies.report` from {root}; do not edit -->",
            "",
            f"Every row of this table, with its caveats; the front page, [{os.path.basename(page)}]({back}), shows the main ones.",
            "",
        ]
        pages[path] = "\n".join(head + body[2:])
    return pages


def render_page(root: str, page_dir: str, figures: list[str]) -> str:
    studies = json.load(open(os.path.join(root, "studies.json")))
    tables = load_tables(root)
    intro = json.load(open(os.path.join(root, "page.json")))
    out = [
        "# Results: the studies' tables beside ours",
        "",
        f"<!-- generated by `python -m policies.report` from {root}; do not edit -->",
        "",
    ]
    out += intro["intro"] + [""]
    out += ["## The studies", ""]
    for key, s in studies.items():
        out.append(
            f"- **{s['short']}**: {s['authors']}, *{s['title']}*, {s['venue']}. `{os.path.relpath(s['file'], page_dir)}` ({key})."
        )
    out += [
        "",
        "## Figures",
        "",
        "Drawn by `python -m policies.report` from the summaries below: success with Wilson 95% intervals (the front rows of",
        "each table), PSNR and SSIM per predicted frame (seeds 6000-6099 of HLPickPlaceRandom-v1), the dataset-size curves,",
        "the trainers' own validation curves (`docs/results/training/`) and the strips of `docs/results/strips/` (one",
        "decision a row: current image, goal, predicted outcome where the policy predicts one, executed outcome; a control",
        "policy's rows are a fifth of its episode apart; `python -m policies.evaluate ... --episodes 1` on test seed 1000).",
        "",
        " ".join(f"![{os.path.basename(f)}]({os.path.relpath(f, page_dir)})" for f in figures),
    ]
    out.append("")
    for study in studies:
        ts = [t for t in tables if t["study"] == study]
        if ts:
            out += [f"## {studies[study]['short']}", ""]
            for t in ts:
                out += render_table(t, page_dir, front=True, root=root)
    out += ["## Deviations common to every table", "", "; ".join(intro["deviations"]) + ".", ""]
    out += intro["outro"] + [""]
    return "\n".join(out)


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_success(tables: list[dict], path: str) -> str | None:
    """Success of each method on each task with its Wilson interval: one panel per table that holds rates (the
    dataset-size table has its own figure), a horizontal bar per (method, task)."""
    panels = [
        t for t in tables if t.get("kind") != "dataset_size" and any("successes" in c for r in front_rows(t) for c in r["cells"])
    ]
    if not panels:
        return None
    plt = _plt()
    cols = min(3, len(panels))
    nrows = (len(panels) + cols - 1) // cols
    bars = [
        [(r, col, c) for r in front_rows(t) for col, c in zip(t["columns"], r["cells"]) if "successes" in c and c["episodes"]]
        for t in panels
    ]
    height = max(len(b) for b in bars)
    fig, axes = plt.subplots(nrows, cols, figsize=(7.0 * cols, 0.24 * height * nrows + 1.2 * nrows), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, t, b in zip(axes.flat, panels, bars):
        methods = list(dict.fromkeys(r["method"] for r, _, _ in b))
        ys, xs, lo, hi, cs, labels = [], [], [], [], [], []
        for i, (r, col, c) in enumerate(b):
            k, n = c["successes"], c["episodes"]
            a_, b_ = wilson(k, n)
            p = k / n
            ys.append(len(b) - 1 - i)
            xs.append(100 * p)
            lo.append(max(0.0, 100 * (p - a_)))
            hi.append(max(0.0, 100 * (b_ - p)))
            cs.append(colours[methods.index(r["method"]) % len(colours)])
            task = col.replace("-v1", "").replace("HL", "") if len(t["columns"]) > 1 and "success" not in col else ""
            labels.append(r["method"][:60] + (f" | {task[:26]}" if task else ""))
        ax.barh(ys, xs, xerr=[lo, hi], color=cs, capsize=2, height=0.7)
        ax.set_yticks(ys)
        ax.set_yticklabels(labels, fontsize=6)
        ax.set_xlim(0, 100)
        ax.set_xlabel("success (%), Wilson 95% interval", fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_title(t["title"].split(":")[0], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def figure_prediction(root: str, path: str) -> str | None:
    """PSNR and SSIM of each predicted frame, per prediction model (``policies.eval_prediction`` outputs)."""
    files = sorted(glob.glob(os.path.join(root, "prediction", "*.json")))
    data = [(os.path.splitext(os.path.basename(f))[0], json.load(open(f))) for f in files]
    data = [(n, d) for n, d in data if d.get("per_frame")]
    if not data:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.0))
    for n, d in data:
        t = range(1, len(d["per_frame"]["psnr"]) + 1)
        axes[0].plot(t, d["per_frame"]["psnr"], label=n)
        axes[1].plot(t, d["per_frame"]["ssim"], label=n)
    for ax, k in zip(axes, ("PSNR (dB)", "SSIM")):
        ax.set_xlabel("predicted frame t", fontsize=8)
        ax.set_ylabel(k, fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def figure_dataset_size(tables: list[dict], path: str) -> str | None:
    """Success against the number of training demos: one panel per table of ``kind`` ``dataset_size`` (its columns
    are demo counts, its rows the curves)."""
    ts = [t for t in tables if t.get("kind") == "dataset_size"]
    if not ts:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(ts), figsize=(4.6 * len(ts), 3.2), squeeze=False)
    for ax, t in zip(axes[0], ts):
        for r in t["rows"]:
            xs, ys, lo, hi = [], [], [], []
            for col, c in zip(t["columns"], r["cells"]):
                if "successes" in c:
                    p = c["successes"] / c["episodes"]
                    a, b = wilson(c["successes"], c["episodes"])
                    xs.append(int(col.split()[0].replace(",", "")))
                    ys.append(100 * p)
                    lo.append(max(0.0, 100 * (p - a)))
                    hi.append(max(0.0, 100 * (b - p)))
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=r["method"][:40])
        ax.set_xscale("log")
        ax.set_xlabel("training demos", fontsize=8)
        ax.set_ylabel("success (%)", fontsize=8)
        ax.set_ylim(-2, 102)
        ax.legend(fontsize=6)
        ax.set_title(t.get("short_title", t["title"].split(":")[0]), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


STRIP_ROWS = 5
"""rows of each strip the figure shows (a low-level MPC makes a row per decision, 10-40 of them)"""


def figure_strips(root: str, path: str) -> str | None:
    """The qualitative strips (``ROOT/strips/*.png``, ``policies.evaluate``'s ``strips/seed_XXXX.png`` renamed
    ``<policy>_<task>_seed<N>.png``) in one figure, two columns, each strip titled by its name and cut to its first
    ``STRIP_ROWS`` rows."""
    files = sorted(glob.glob(os.path.join(root, "strips", "*.png")))
    if not files:
        return None
    import imageio.v2 as imageio

    plt = _plt()
    images = [imageio.imread(f) for f in files]
    rows_px = [im.shape[1] // 4 - 1 for im in images]  # four images and three 2-px gaps a row: an image's height
    cut = [im.shape[0] > STRIP_ROWS * h for im, h in zip(images, rows_px)]
    images = [im[: STRIP_ROWS * h] for im, h in zip(images, rows_px)]
    cols = 2
    rows = (len(files) + cols - 1) // cols
    heights = [max(im.shape[0] for im in images[r * cols : (r + 1) * cols]) for r in range(rows)]
    fig, axes = plt.subplots(
        rows, cols, figsize=(8.0, sum(heights) / 64 * 1.25 + 0.4 * rows), squeeze=False, gridspec_kw=dict(height_ratios=heights)
    )
    for ax in axes.flat:
        ax.axis("off")
    for ax, f, im, c in zip(axes.flat, files, images, cut):
        ax.imshow(im)
        ax.set_anchor("N")
        more = f" (first {STRIP_ROWS} decisions)" if c else ""
        ax.set_title(os.path.splitext(os.path.basename(f))[0] + more + "\ncurrent | goal | predicted | executed", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


CURVE_METRICS = {
    "val_mse": ("action error (MSE), log scale", True),
    "val_psnr_last": ("last frame's PSNR (dB)", False),
    "val_accuracy": ("accuracy", False),
    "val_px_err": ("pick/place pixel error, log scale", True),
}
"""the validation metric a run's curve shows (the first its ``metrics.jsonl`` holds), its axis label and scale"""


def figure_training(root: str, path: str) -> str | None:
    """Each committed training run's validation curve (``docs/results/training/<run>.jsonl``), one panel per metric,
    so families with different metrics (action error, PSNR) do not share an axis."""
    files = sorted(glob.glob(os.path.join(root, "training", "*.jsonl")))
    runs: dict[str, list] = {}
    for f in files:
        rows = [json.loads(line) for line in open(f) if line.strip()]
        key = next((k for k in CURVE_METRICS if rows and k in rows[-1]), None)
        if key is None:
            raise SummaryError(f"{f}: no validation metric among {', '.join(CURVE_METRICS)} in its last row")
        runs.setdefault(key, []).append((os.path.basename(f)[:-6], rows))
    if not runs:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(runs), figsize=(4.6 * len(runs), 3.2), squeeze=False)
    for ax, (key, group) in zip(axes[0], runs.items()):
        label, log = CURVE_METRICS[key]
        for name, rows in group:
            (line,) = ax.plot([r["step"] for r in rows], [r[key] for r in rows], marker=".", label=name)
            train = "train_" + key[len("val_") :]
            if all(train in r for r in rows):  # the training split's running mean beside it, dashed: the gap is the overfit
                ax.plot([r["step"] for r in rows], [r[train] for r in rows], ls="--", lw=0.8, color=line.get_color())
        if log:  # a metric that reaches 0 (a pixel error) gets a linear stretch at the bottom of its log axis
            zero = any(r[key] <= 0 for _, rows in group for r in rows)
            ax.set_yscale("symlog", linthresh=0.1) if zero else ax.set_yscale("log")
        ax.set_xlabel("step", fontsize=8)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(fontsize=6)
    fig.suptitle("validation (EMA weights, solid); training batches (live weights, dashed)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


HEADLINE_START, HEADLINE_END = "<!-- headline:start (python -m policies.report) -->", "<!-- headline:end -->"


def headline(root: str = "docs/results") -> str:
    """README's headline table: the cells ``page.json``'s ``headline`` picks (table id, the study's row and column, or the
    study's number as ``study``; our row by its ``method``, so rows added to a table move nothing), rendered from the
    same summaries as the page."""
    spec = json.load(open(os.path.join(root, "page.json"))).get("headline", [])
    tables = {t["table"]: t for t in load_tables(root)}
    out = ["| result | the study | ours | seeds |", "|---|---|---|---|"]
    for h in spec:
        if h["table"] not in tables:
            raise SummaryError(f"{root}/page.json: headline names an unknown table {h['table']!r}")
        t = tables[h["table"]]
        if "study" in h:  # the study's number given in the spec (a table whose study rows group several numbers)
            theirs = h["study"]
        elif h.get("study_row") is not None:
            if not 0 <= h["study_row"] < len(t["study_rows"]):
                raise SummaryError(
                    f"{root}/page.json: headline {h['label']!r}: table {h['table']!r} has no study row {h['study_row']}"
                )
            theirs = t["study_rows"][h["study_row"]]["cells"][h["col"]]
        else:
            theirs = "-"
        rows = [r for r in t["rows"] if r["method"] == h["row"]]
        if len(rows) != 1:
            raise SummaryError(
                f"{root}/page.json: headline {h['label']!r}: table {h['table']!r} has {len(rows)} rows named {h['row']!r}"
            )
        row = rows[0]
        out.append(f"| {h['label']} | {theirs} | {cell_text(row['cells'][h['col']])} | {row.get('seeds', '')} |")
    return "\n".join([HEADLINE_START, *out, HEADLINE_END])


def with_headline(readme: str, root: str = "docs/results") -> str:
    """``readme`` with its headline block replaced by the current one (an error if the markers are missing)."""
    a, b = readme.find(HEADLINE_START), readme.find(HEADLINE_END)
    if a < 0 or b < 0:
        raise SummaryError(f"README.md has no headline markers ({HEADLINE_START} ... {HEADLINE_END})")
    return readme[:a] + headline(root) + readme[b + len(HEADLINE_END) :]


def build(root: str = "docs/results", page: str = "docs/results.md", figures: bool = True) -> str:
    """Render the page (and, with ``figures``, its PNGs under ROOT/figures/); returns the page's text."""
    tables = load_tables(root)
    figs = []
    fig_dir = os.path.join(root, "figures")
    makers = [
        ("success.png", lambda p: figure_success(tables, p)),
        ("prediction_per_frame.png", lambda p: figure_prediction(root, p)),
        ("bc_dataset_size.png", lambda p: figure_dataset_size(tables, p)),
        ("training_curves.png", lambda p: figure_training(root, p)),
        ("strips.png", lambda p: figure_strips(root, p)),
    ]
    for name, make in makers:
        p = os.path.join(fig_dir, name)
        if figures:
            os.makedirs(fig_dir, exist_ok=True)
            if make(p):
                figs.append(p)
            elif os.path.exists(p):  # nothing to draw any more: a figure left from earlier summaries goes
                os.remove(p)
        elif os.path.exists(p):
            figs.append(p)
    page_dir = os.path.dirname(os.path.abspath(page)) if os.path.isabs(page) else os.path.dirname(page) or "."
    return render_page(root, page_dir, figs)


def build_all(root: str = "docs/results", page: str = "docs/results.md", figures: bool = True) -> dict[str, str]:
    """The front page and every table's own page, keyed by path (``build``, ``render_details``)."""
    return {page: build(root, page, figures), **render_details(root, page)}
