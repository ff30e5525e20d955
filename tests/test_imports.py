"""Imports flow one way down the pipeline: the dataset format, tasks, the shared learning core, model families,
planning, policies, evaluation; no module imports one of a later layer (lazy imports inside functions count too),
and families do not import each other. The trainers' CLIs (``<family>.train``) sit on top: they may use the
harness (checkpoint selection by rollouts), and no module imports them; so does the BC probes' CLI
(``policies.bc.probes``), which runs a trained policy in its closed loop."""

from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("demos", "hl_tasks", "policies", "transporter_baseline")
LAYERS = [  # (module prefix, layer); the longest matching prefix wins
    ("demos", 0),
    ("hl_tasks", 1),
    ("policies.train", 2),
    ("policies.options", 2),
    ("policies.stats", 2),
    ("policies.predictive", 3),
    ("policies.gqcnn", 3),
    ("policies.bc", 3),
    ("transporter_baseline", 3),
    ("policies.planning", 4),
    ("policies", 5),
    ("policies.registry", 5),
    ("policies.agents", 5),
    ("policies.models", 5),
    ("policies.evaluate", 6),
    ("policies.evaluate_merge", 6),
    ("policies.selection", 6),
    ("policies.eval_prediction", 6),
    ("policies.report", 6),
    ("policies.export_checkpoint", 6),
    ("policies.bc.train", 7),
    ("policies.bc.probes", 7),
    ("policies.predictive.train", 7),
    ("policies.gqcnn.train", 7),
    ("transporter_baseline.train", 7),
    ("policies.train_cli", 7),
]
FAMILIES = ("policies.predictive", "policies.gqcnn", "policies.bc", "transporter_baseline")


def _modules() -> dict[str, set[str]]:
    out = {}
    for pkg in PACKAGES:
        for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if not f.endswith(".py"):
                    continue
                path = os.path.join(dirpath, f)
                name = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".").removesuffix(".__init__")
                imported = set()
                for node in ast.walk(ast.parse(open(path).read())):
                    if isinstance(node, ast.Import):
                        imported |= {a.name for a in node.names}
                    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                        imported |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
                out[name] = {m for m in imported if m.split(".")[0] in PACKAGES}
    return out


def _layer(name: str) -> int:
    best = max((p for p, _ in LAYERS if name == p or name.startswith(p + ".")), key=len)
    return dict(LAYERS)[best]


def _family(name: str) -> str | None:
    return next((f for f in FAMILIES if name == f or name.startswith(f + ".")), None)


def test_imports_point_back_along_the_pipeline():
    mods = _modules()
    bad = []
    for mod, imported in mods.items():
        for target in imported:
            while target and target not in mods:  # "pkg.module.Name" -> "pkg.module"
                target = target.rpartition(".")[0]
            if not target or target == mod or mod.startswith(target + "."):
                continue
            if _layer(target) > _layer(mod):
                bad.append(f"{mod} (layer {_layer(mod)}) imports {target} (layer {_layer(target)})")
            elif _family(mod) and _family(target) and _family(mod) != _family(target) and _layer(target) == 3:
                bad.append(f"{mod} imports another family's {target}")
    assert not bad, "\n".join(sorted(set(bad)))
