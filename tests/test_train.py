"""The shared training loop (resume, schedule, EMA, device), the split and seed rules, typed policy options,
the checkpoint registry, and the harness's refusal to evaluate on training seeds."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import torch

from policies.train import TrainArgs, fit
from policies.train.schedule import EMA, lr_at


class ToyConfig:
    def to_dict(self) -> dict:
        return dict(width=3)


class Toy(torch.nn.Module):
    kind = "toy"

    def __init__(self):
        super().__init__()
        self.cfg = ToyConfig()
        self.lin = torch.nn.Linear(3, 4)
        self.norm = torch.nn.BatchNorm1d(4)  # buffers that change every step: the EMA copies them when it is used
        self.out = torch.nn.Linear(4, 1)
        self.drop = torch.nn.Dropout(0.2)  # uses the global torch RNG: a resume must restore it

    def forward(self, x):
        return self.out(self.drop(torch.relu(self.norm(self.lin(x)))))


class ToyFamily:
    """Regression onto the sum of the inputs, with noise from both of the loop's generators."""

    name = "toy"
    select_metric = "mse"
    select_mode = "min"

    def build_model(self):
        return Toy()

    def batch(self, step, gen, rng):
        x = torch.randn(16, 3, generator=gen)
        return dict(x=x, y=x.sum(1, keepdim=True) + 0.01 * float(rng.normal()))

    def loss(self, model, b):
        loss = ((model(b["x"]) - b["y"]) ** 2).mean()
        return loss, dict(mse=float(loss.detach()))

    def validate(self, model, device):
        x = torch.linspace(-1, 1, 12, device=device).reshape(4, 3)
        return dict(mse=float(((model(x) - x.sum(1, keepdim=True)) ** 2).mean()))

    def data_card(self):
        return [dict(path="toy", env_id="HLRelocate-v1", episodes=3, seeds=[[0, 2]])]


def _args(out, **kw) -> TrainArgs:
    base = dict(data=["toy"], out=str(out), steps=40, eval_every=10, warmup=5, lr=1e-2, ema=0.9, quiet=True, device="cpu")
    base.update(kw)
    return TrainArgs(**base)


def _untimed(path) -> list[dict]:
    rows = [json.loads(line) for line in open(path)]
    return [{k: v for k, v in r.items() if k not in ("seconds", "steps_per_second")} for r in rows]


def test_training_n_steps_equals_n_over_2_and_a_resume_bit_for_bit(tmp_path):
    fit(ToyFamily(), _args(tmp_path / "full"))
    fit(ToyFamily(), _args(tmp_path / "half", stop_at=20))
    with pytest.raises(SystemExit, match="--auto-resume"):
        fit(ToyFamily(), _args(tmp_path / "half"))
    fit(ToyFamily(), _args(tmp_path / "half", auto_resume=True))
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "half" / "last.pt", weights_only=True)
    assert a["step"] == b["step"] == 40
    for k in a["state_dict"]:  # the EMA weights (what is shipped), the raw weights and Adam's moments
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
        assert torch.equal(a["train_state"]["weights"][k], b["train_state"]["weights"][k]), k
    for sa, sb in zip(a["train_state"]["optimizer"]["state"].values(), b["train_state"]["optimizer"]["state"].values()):
        assert torch.equal(sa["exp_avg"], sb["exp_avg"]) and torch.equal(sa["exp_avg_sq"], sb["exp_avg_sq"])
    assert a["train_state"]["ema"]["updates"] == b["train_state"]["ema"]["updates"] == 40
    assert _untimed(tmp_path / "full" / "metrics.jsonl") == _untimed(tmp_path / "half" / "metrics.jsonl")
    assert [r["step"] for r in _untimed(tmp_path / "half" / "metrics.jsonl")] == [10, 20, 30, 40]
    # best.pt holds the EMA weights of the best validation and the card of its data
    best = torch.load(tmp_path / "full" / "best.pt", weights_only=True)
    card = best["extra"]["card"]
    assert card["family"] == "toy" and card["training_data"][0]["seeds"] == [[0, 2]] and "train_state" not in best
    assert (tmp_path / "full" / "curves.png").exists()
    # stopped between two validations: the weights still match, the stopped run has one more record
    fit(ToyFamily(), _args(tmp_path / "odd", stop_at=15))
    fit(ToyFamily(), _args(tmp_path / "odd", auto_resume=True))
    c = torch.load(tmp_path / "odd" / "last.pt", weights_only=True)
    assert all(torch.equal(a["state_dict"][k], c["state_dict"][k]) for k in a["state_dict"])
    assert [r["step"] for r in _untimed(tmp_path / "odd" / "metrics.jsonl")] == [10, 15, 20, 30, 40]


def test_the_schedule_warms_up_then_decays_as_a_cosine():
    assert lr_at(0, 1.0, 100, "cosine", warmup=10) == pytest.approx(0.1)
    assert lr_at(9, 1.0, 100, "cosine", warmup=10) == pytest.approx(1.0)
    assert lr_at(10, 1.0, 100, "cosine", warmup=10) == pytest.approx(1.0)
    assert lr_at(55, 1.0, 100, "cosine", warmup=10) == pytest.approx(0.5)
    assert lr_at(100, 1.0, 100, "cosine", warmup=10) == pytest.approx(0.0)
    assert lr_at(100, 1.0, 100, "cosine", warmup=10, min_ratio=0.1) == pytest.approx(0.1)
    assert lr_at(70, 2.0, 100, "constant", warmup=10) == 2.0
    with pytest.raises(ValueError, match="unknown schedule"):
        lr_at(0, 1.0, 10, "linear")


def test_the_ema_averages_with_a_ramped_decay_and_copies_buffers():
    m = torch.nn.BatchNorm1d(1)
    with torch.no_grad():
        m.weight.fill_(0.0)
    ema = EMA(m, 0.9)
    with torch.no_grad():
        m.weight.fill_(1.0)
        m.running_mean.fill_(5.0)
    ema.update(m)  # decay min(0.9, 1/10) = 0.1
    assert float(ema.model.weight) == pytest.approx(0.9)
    assert float(ema.model.running_mean) == 0.0  # buffers are copied when the average is used, not every step
    ema.sync_buffers(m)
    assert float(ema.model.running_mean) == 5.0
    for _ in range(200):
        ema.update(m)
    assert ema.current_decay() == 0.9 and float(ema.model.weight) == pytest.approx(1.0, abs=1e-6)
    assert not ema.model.weight.requires_grad


def test_device_cpu_end_to_end_and_cuda_refused_without_a_gpu(tmp_path):
    r = fit(ToyFamily(), _args(tmp_path / "cpu", steps=10, device="cpu"))
    assert r["device"] == "cpu" and r["best_step"] is not None
    if not torch.cuda.is_available():
        with pytest.raises(SystemExit, match="no CUDA device"):
            fit(ToyFamily(), _args(tmp_path / "cuda", steps=10, device="cuda"))


def test_the_split_and_seed_rules():
    from policies.train.seeds import overlap, reserved_in, seed_ranges, split_of, split_positions

    assert [split_of(i) for i in (0, 5, 10, 15, 3, 1009)] == ["test", "val", "test", "val", "train", "train"]
    assert split_positions([10, 11, 15, 20]) == dict(train=[1], val=[2], test=[0, 3])
    assert seed_ranges([5, 0, 1, 2, 7, 6]) == [[0, 2], [5, 7]]
    data = [dict(path="d", env_id="HLRelocate-v1", episodes=600, seeds=[[0, 599]])]
    assert overlap(data, "HLRelocate-v1", range(590, 610)) == list(range(590, 600))
    assert overlap(data, "HLRelocate-v1", range(1000, 1100)) == []
    assert overlap(data, "HLPlaceRoundBowl-v1", range(0, 10)) == []  # seeds are per task
    assert reserved_in([dict(path="d", env_id="E", seeds=[[990, 1010]])])[0].startswith("d (E): 11 episodes")


def test_wilson_interval():
    from policies.stats import bootstrap_mean, wilson

    lo, hi = wilson(85, 100)
    assert lo == pytest.approx(0.7672, abs=1e-3) and hi == pytest.approx(0.9069, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0) and wilson(0, 0) == (0.0, 1.0)
    lo, hi = bootstrap_mean([1.0, 2.0, 3.0, 4.0])
    assert 1.0 <= lo < 2.5 < hi <= 4.0


def test_unknown_or_mistyped_options_are_refused_with_the_valid_names():
    from policies.options import describe_options
    from policies.registry import make_policy, policy_class

    with pytest.raises(SystemExit, match="unknown option.*sampels.*valid options: samples, elites"):
        make_policy("visual_planner", sampels="100")
    with pytest.raises(SystemExit, match="samples='1x': expected int"):
        make_policy("visual_planner", samples="1x")
    with pytest.raises(SystemExit, match="choose one of l1, l2, l1_tol"):
        make_policy("visual_planner", cost="l3")
    with pytest.raises(SystemExit, match="valid options: none"):
        make_policy("oracle", samples="1")
    p = make_policy("visual_planner")  # the defaults are Table 5's settings
    assert (p.opts.samples, p.opts.snap, p.opts.cost, p.opts.tolerance) == (100, True, "l1_tol", 0.05)
    assert make_policy("bc_state", binary_gripper="0").opts.binary_gripper is False
    text = describe_options(policy_class("visual_planner").Options)
    assert "samples: int = 100" in text and "CEM candidates per iteration" in text


def test_evaluating_a_checkpoint_on_its_training_seeds_is_refused(tmp_path):
    from policies.evaluate import Args, evaluate

    with pytest.raises(SystemExit, match=r"bc_state was trained on HLRelocate-v1 seeds 590-599"):
        evaluate(Args(policy="bc_state", env="HLRelocate-v1", out=str(tmp_path / "e"), episodes=20, seed=590, quiet=True))
    assert not os.path.exists(tmp_path / "e")
    assert Args(policy="oracle").seed == 1000


@pytest.mark.parametrize(
    "name",
    [
        "predictive",
        "cvae",
        "babbling",
        "foresight",
        "gqcnn",
        "transporter",
        "transporter_goal",
        "bc_state",
        "bc_transformer",
        "bc_image",
    ],
)
def test_every_shipped_checkpoint_loads_through_the_registry_with_its_recorded_output(name):
    from shipped_outputs import REF, fixed_output

    from policies.train.zoo import SHIPPED, card_of

    assert set(SHIPPED) == set(json.load(open(REF)))
    want = json.load(open(REF))[name]
    got = fixed_output(name)
    assert np.allclose(got, want, atol=2e-5), name
    assert os.path.getsize(SHIPPED[name].path) < 5e6
    card = card_of(name)
    assert card["training_data"] and all(e["env_id"].startswith("HL") for e in card["training_data"])
    assert math.isfinite(sum(got))


def test_rollout_selection_ranks_by_success_then_score_then_the_later_step():
    from policies.selection import rank

    rows = [
        dict(step=10, success_rate=0.8, avg_score=50.0),
        dict(step=20, success_rate=0.8, avg_score=60.0),
        dict(step=30, success_rate=0.7, avg_score=90.0),
        dict(step=40, success_rate=0.8, avg_score=60.0),
    ]
    assert max(rows, key=rank)["step"] == 40
    rows[3]["avg_score"] = 59.0
    assert max(rows, key=rank)["step"] == 20
    assert (
        max([dict(step=5, success_rate=0.5, avg_score=None), dict(step=3, success_rate=0.5, avg_score=None)], key=rank)["step"]
        == 5
    )
