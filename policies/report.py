"""The results front page, and markdown tables from result files (so the docs are pasted from outputs, not typed).

    python -m policies.report                                        # docs/results.md + figures from docs/results/
    python -m policies.report --check                                # are docs/results.md and its tables' pages up to date?

python -m policies.report prediction runs/eval/pred/*.json     # Tables 1-3 (eval_prediction JSONs)
python -m policies.report evaluation runs/eval/*/*/summary.json  # success / CEM iterations / time
python -m policies.report bc runs/bc_train/NAME ...              # BC Table 1 (pairs with runs/eval/bc/NAME)
python -m policies.report bc --eval-root runs/eval/bc3 runs/bc_train3/NAME ...
python -m policies.report picks runs/eval/gqcnn/*/summary.json   # Table 7: what each pick held
"""

from __future__ import annotations

import glob
import json
import os
import sys

import numpy as np


def _ms(d, scale=1.0, digits=2):
    if not d or d.get("mean") is None:
        return "n/a"
    return f"{d['mean'] * scale:.{digits}f} ± {d['se'] * scale:.{digits}f}"


def prediction(paths: list[str]) -> str:
    rows = [(p, json.load(open(p))) for p in paths]
    out = _head("model (file)", "examples", "last PSNR", "last SSIM", "seq PSNR", "seq SSIM")
    for p, d in rows:
        out.append(
            f"| {d['kind']} `{p}` | {d['examples']} | {_ms(d['psnr_last'])} | {_ms(d['ssim_last'], digits=3)} | "
            f"{_ms(d['psnr_seq'])} | {_ms(d['ssim_seq'], digits=3)} |"
        )
    out += [""] + _head("model (file)", "approach PSNR / SSIM", "grasp", "move", "release")
    for p, d in rows:
        if not d.get("per_stage"):
            continue
        cells = [f"{_ms(v['psnr'])} / {_ms(v['ssim'], digits=3)}" for v in d["per_stage"].values()]
        out.append(f"| {d['kind']} `{p}` | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _head(*cols: str) -> list[str]:
    """A markdown table's header row and separator."""
    return ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]


def _episodes(summary: dict) -> str:
    """``N (first-last seed)`` of an evaluation summary."""
    return f"{summary['episodes']} ({min(summary['seeds'])}-{max(summary['seeds'])})"


def evaluation(paths: list[str]) -> str:
    out = _head(
        "policy",
        "task",
        "episodes (seeds)",
        "success",
        "avg CEM iterations (solved)",
        "avg decisions",
        "plan s / decision",
        "pick success",
    )
    for p in paths:
        s = json.load(open(p))
        it = "n/a"
        if s["avg_cem_iterations"] is not None:
            solved = s["avg_cem_iterations_solved"]
            it = f"{s['avg_cem_iterations']:.2f} ({'-' if solved is None else f'{solved:.2f}'})"
        pk = "n/a" if s["pick_success_rate"] is None else f"{100 * s['pick_success_rate']:.0f}%"
        opts = ", ".join(f"{k}={v}" for k, v in sorted(s.get("options_given", s.get("options", {})).items()))
        name = f"{s['policy']} ({opts})" if opts else s["policy"]
        ci = s.get("success_ci95")
        rate = f"{100 * s['success_rate']:.0f}%" + (f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]" if ci else "")
        out.append(
            f"| {name} | {s['env_id']} | {_episodes(s)} | {rate} | {it} | "
            f"{s['avg_steps']:.2f} | {s['avg_plan_seconds']:.2f} | {pk} |"
        )
    return "\n".join(out)


def _rate(v) -> str:
    """Batches per second, or n/a for a run whose last invocation trained no steps (resumed at its end)."""
    return "n/a" if v is None else f"{v:.1f}"


def bc(train_dirs: list[str], eval_root: str = "runs/eval/bc") -> str:
    """One row per BC run: its ``result.json`` (training) and ``EVAL_ROOT/<name>/summary.json`` (test episodes)."""
    import os

    out = _head(
        "model (run)",
        "train demos",
        "test episodes (seeds)",
        "score (of steps)",
        "success",
        "success at end",
        "parameters",
        "batches/s",
    )
    for d in train_dirs:
        rp = os.path.join(d, "result.json")
        if not os.path.exists(rp):  # a run still training (or stopped before its end): say so, do not guess
            out.append(f"| `{os.path.basename(d.rstrip('/'))}`: no result.json (training not finished) |" + " |" * 7)
            continue
        r = json.load(open(rp))
        sp = os.path.join(eval_root, os.path.basename(d.rstrip("/")), "summary.json")
        s = json.load(open(sp)) if os.path.exists(sp) else None
        seeds = _episodes(s) if s else "not run"
        cells = (
            (
                f"{s['avg_score']:.1f} / {s['max_steps']}",
                f"{100 * s['success_rate']:.0f}%",
                f"{100 * s['success_at_end_rate']:.0f}%",
            )
            if s
            else ("", "", "")
        )
        out.append(
            f"| {r['model']} (`{os.path.basename(d.rstrip('/'))}`, {r['steps']} steps) | {r['train_episodes']} | {seeds} | "
            + " | ".join(cells)
            + f" | {r['params']:,} | {_rate(r.get('steps_per_second_this_run', r.get('batches_per_second_this_run')))} |"
        )
    return "\n".join(out)


def _first_decision_scores(summary_path: str) -> tuple[list[float], list[float]]:
    """The first decision's best grasp quality on the target's mask and off it, per episode (``episodes.jsonl``
    beside the summary; policies that record ``quality_on_target`` / ``quality_off_target``)."""
    on, off = [], []
    p = os.path.join(os.path.dirname(summary_path), "episodes.jsonl")
    if os.path.exists(p):
        for line in open(p):
            info = (json.loads(line).get("decision_info") or [{}])[0] if line.strip() else {}
            if info.get("quality_on_target") is not None:
                on.append(info["quality_on_target"])
            if info.get("quality_off_target") is not None:
                off.append(info["quality_off_target"])
    return on, off


def picks(paths: list[str]) -> str:
    out = _head(
        "policy",
        "task",
        "episodes (seeds)",
        "first-pick success",
        "target",
        "missed",
        "dropped",
        "bowl",
        "distractor",
        "best quality on / off the target (median, first decision)",
        "plan s / decision",
    )
    for p in paths:
        s = json.load(open(p))
        o = s["pick_outcomes"]
        fp = "n/a" if s.get("first_pick_success_rate") is None else f"{100 * s['first_pick_success_rate']:.0f}%"
        given = s.get("options_given") or {}
        name = s["policy"] + (" (" + ", ".join(f"{k}={v}" for k, v in sorted(given.items())) + ")" if given else "")
        on, off = _first_decision_scores(p)
        q = f"{np.median(on):.4f} / {np.median(off):.4f}" if on and off else "n/a"
        out.append(
            f"| {name} | {s['env_id']} | {_episodes(s)} | {fp} | "
            + " | ".join(str(o[k]) for k in ("target", "missed", "dropped", "bowl", "distractor"))
            + f" | {q} | {s['avg_plan_seconds']:.2f} |"
        )
    return "\n".join(out)


def main(argv: list[str]) -> int:
    tables = {"prediction": prediction, "evaluation": evaluation, "bc": bc, "picks": picks}
    if "-h" in argv or "--help" in argv:
        print(__doc__)
        return 0
    known = {"--check"} if not argv or argv[0] not in tables else {"--eval-root"} if argv[0] == "bc" else set()
    unknown = [a for a in argv if a.startswith("-") and a not in known]
    if unknown:
        print(f"error: unknown option {unknown[0]} (see python -m policies.report --help)", file=sys.stderr)
        return 2
    if not argv or argv == ["--check"]:
        from policies.results_page import SummaryError, build_all, with_headline

        try:
            pages = build_all(figures=not argv)
            readme = open("README.md").read()
            new_readme = with_headline(readme)
        except SummaryError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        pages["README.md"] = new_readme
        stale = sorted(set(glob.glob("docs/results/details/*.md")) - set(pages))
        if argv:
            differ = [p for p, text in pages.items() if not os.path.exists(p) or open(p).read() != text] + stale
            print(
                "docs/results.md, the tables' pages and README's headline are up to date"
                if not differ
                else f"differs from the summaries: {', '.join(differ)}: run python -m policies.report"
            )
            return 1 if differ else 0
        for p, text in pages.items():
            os.makedirs(os.path.dirname(p) or ".", exist_ok=True)
            with open(p, "w") as f:
                f.write(text)
        for p in stale:  # the page of a table whose summary is gone
            os.remove(p)
        print("wrote docs/results.md, docs/results/details/, docs/results/figures/ and README's headline")
        return 0
    if len(argv) < 2 or argv[0] not in tables:
        print(__doc__, file=sys.stderr)
        return 2
    args = argv[1:]
    if argv[0] == "bc" and "--eval-root" in args:
        i = args.index("--eval-root")
        if i + 1 >= len(args):
            print("error: --eval-root needs a folder", file=sys.stderr)
            return 2
        root = args[i + 1]
        print(bc(args[:i] + args[i + 2 :], eval_root=root))
        return 0
    print(tables[argv[0]](args))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
