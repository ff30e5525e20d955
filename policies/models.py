"""``load(name_or_path)``: any checkpoint of the project (a shipped name of ``policies.train.zoo`` or a file) as
the model of the stored kind, in eval mode, with the checkpoint's dict."""

from __future__ import annotations


def load(name_or_path: str):
    from policies.train.checkpoint_io import load_state
    from policies.train.zoo import resolve

    kind = load_state(resolve(name_or_path))["kind"]
    if kind == "bc":
        from policies.bc.checkpoint import load_bc

        return load_bc(name_or_path)
    if kind in ("svg", "cvae"):
        from policies.predictive.checkpoint import load_model

        return load_model(name_or_path)
    if kind == "gqcnn":
        from policies.gqcnn.network import load_model

        return load_model(name_or_path)
    if kind == "transporter":
        from transporter_baseline.checkpoint import load

        return load(name_or_path)
    raise ValueError(f"{name_or_path}: unknown checkpoint kind {kind!r}")
