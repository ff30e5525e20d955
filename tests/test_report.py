"""The results tables of ``policies.report`` (pure formatting of result files)."""

from __future__ import annotations

import json

from policies import report


def test_bc_table_has_a_row_per_run_and_names_unfinished_runs(tmp_path):
    done, running = tmp_path / "train" / "bc_lstm", tmp_path / "train" / "bc_cnn"
    done.mkdir(parents=True)
    running.mkdir(parents=True)
    (done / "result.json").write_text(
        json.dumps(dict(model="bc_lstm", steps=300, train_episodes=7, params=1234, batches_per_second_this_run=12.5))
    )
    ev = tmp_path / "eval" / "bc_lstm"
    ev.mkdir(parents=True)
    (ev / "summary.json").write_text(
        json.dumps(
            dict(
                avg_score=42.0,
                max_steps=150,
                success_rate=0.9,
                success_at_end_rate=0.8,
                episodes=10,
                seeds=list(range(1000, 1010)),
            )
        )
    )
    table = report.bc([str(done), str(running)], eval_root=str(tmp_path / "eval"))
    lines = table.splitlines()
    assert len(lines) == 4  # header, rule, two runs
    assert "bc_lstm (`bc_lstm`, 300 steps) | 7 |" in lines[2] and "42.0 / 150 | 90% | 80% | 1,234 | 12.5 |" in lines[2]
    assert "`bc_cnn`: no result.json (training not finished)" in lines[3]
    assert lines[3].count("|") == lines[0].count("|")


def test_bc_table_says_na_for_a_run_resumed_at_its_end(tmp_path):
    d = tmp_path / "bc_cnn_transformer"
    d.mkdir()
    (d / "result.json").write_text(
        json.dumps(dict(model="bc_cnn_transformer", steps=1500, train_episodes=438, params=99, batches_per_second_this_run=None))
    )
    row = report.bc([str(d)], eval_root=str(tmp_path / "eval")).splitlines()[2]
    assert row.endswith("| 99 | n/a |") and "not run" in row
