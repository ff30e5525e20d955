"""``metrics.jsonl`` (one JSON record per validation) and the PNG of the training curves."""

from __future__ import annotations

import json
import os


class MetricsLog:
    def __init__(self, path: str):
        self.path = path

    def read(self) -> list[dict]:
        if not os.path.exists(self.path):
            return []
        out = []
        with open(self.path) as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise SystemExit(f"error: {self.path} line {n} is not JSON ({e})") from e
        return out

    def truncate_after(self, step: int) -> None:
        """Drop records after ``step`` (a resume from a checkpoint of that step repeats them)."""
        keep = [r for r in self.read() if int(r["step"]) <= step]
        tmp = self.path + ".tmp"
        with open(tmp, "w") as f:
            for r in keep:
                f.write(json.dumps(r) + "\n")
        os.replace(tmp, self.path)

    def append(self, rec: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(rec) + "\n")


def plot_curves(metrics_path: str, png: str, highlight: str | None = None) -> None:
    """Training loss, learning rate and every validation number against the step, one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = MetricsLog(metrics_path).read()
    if not rows:
        return
    keys = ["train_loss", "lr"] + sorted(k for k in rows[-1] if k.startswith("val_") and isinstance(rows[-1][k], (int, float)))
    if highlight and f"val_{highlight}" in keys:
        keys.remove(f"val_{highlight}")
        keys.insert(1, f"val_{highlight}")
    keys = keys[:8]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.0 * len(keys), 2.6), squeeze=False)
    steps = [r["step"] for r in rows]
    for ax, k in zip(axes[0], keys):
        ax.plot(steps, [r.get(k, float("nan")) for r in rows], marker="." if len(rows) < 30 else None)
        ax.set_title(k, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    tmp = png + ".tmp.png"
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    os.replace(tmp, png)
