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


def _fixture(root):
    import os

    os.makedirs(root / "tables")
    os.makedirs(root / "prediction")
    os.makedirs(root / "training")
    (root / "studies.json").write_text(
        json.dumps({"s1": dict(short="Study 1", title="T", authors="A", venue="V", file="paper.txt")})
    )
    (root / "page.json").write_text(json.dumps(dict(intro=["intro"], deviations=["sim"], outro=["machine"])))
    (root / "prediction" / "m.json").write_text(
        json.dumps(dict(psnr_last=dict(mean=30.0, se=0.5, ci95=[29.0, 31.0]), per_frame=dict(psnr=[30.0, 29.0], ssim=[0.9, 0.8])))
    )
    (root / "ev.json").write_text(json.dumps(dict(successes=17, episodes=20, avg_cem_iterations=3.25)))
    (root / "training" / "run.jsonl").write_text(
        json.dumps(dict(step=10, val_mse=0.1)) + "\n" + json.dumps(dict(step=20, val_mse=0.05)) + "\n"
    )
    (root / "training" / "predictor.jsonl").write_text(json.dumps(dict(step=10, val_psnr_last=20.5)) + "\n")
    table = dict(
        table="s1-t5",
        order=1,
        study="s1",
        title="Table 5: planning",
        columns=["task A", "task B"],
        study_rows=[dict(method="theirs", cells=["70%", "10%"])],
        rows=[
            dict(
                method="ours",
                command="python -m x",
                source="notebook",
                seeds="1000-1019",
                cells=[
                    dict(successes=19, episodes=20, note="3 it"),
                    dict(file="ev.json", key="success", note_from=["avg_cem_iterations", "{:.1f} it"]),
                ],
            ),
            dict(
                method="model",
                command="python -m y",
                source="notebook",
                cells=[dict(file="prediction/m.json", key="psnr_last"), dict(text="n/a")],
            ),
        ],
    )
    size = dict(
        table="s1-size",
        order=2,
        study="s1",
        kind="dataset_size",
        title="Figure: size",
        columns=["10 demos", "100 demos"],
        study_rows=[],
        rows=[dict(method="bc", command="c", source="s", cells=[dict(successes=1, episodes=10), dict(successes=8, episodes=10)])],
    )
    (root / "tables" / "t5.json").write_text(json.dumps(table))
    (root / "tables" / "size.json").write_text(json.dumps(size))
    import imageio.v2 as imageio
    import numpy as np

    os.makedirs(root / "strips")
    for name, rows in (("short", 2), ("long", 9)):  # rows of 4 images 8 px tall with 2-px gaps, as policies.evaluate writes
        imageio.imwrite(root / "strips" / f"{name}_Task_seed1000.png", np.full((8 * rows, 4 * 8 + 3 * 2, 3), 128, np.uint8))


def test_the_results_page_renders_every_table_and_figure_from_summaries(tmp_path):
    import os

    from policies.results_page import build

    root = tmp_path / "results"
    _fixture(root)
    page = build(root=str(root), page=str(tmp_path / "results.md"))
    assert "95% [76, 99] (19/20), 3 it" in page and "85% [64, 95] (17/20), 3.2 it" in page  # Wilson intervals computed here
    assert "30.00 ± 0.50 [29.00, 31.00]" in page and "| study: theirs | 70% | 10% |" in page
    assert "`python -m x` (notebook; seeds 1000-1019)" in page
    for f in ("success.png", "prediction_per_frame.png", "bc_dataset_size.png", "training_curves.png", "strips.png"):
        assert os.path.getsize(root / "figures" / f) > 1000, f
        assert f"results/figures/{f}" in page


def test_a_summary_missing_a_field_is_an_error_naming_the_file(tmp_path):
    import pytest

    from policies.results_page import SummaryError, build

    root = tmp_path / "results"
    _fixture(root)
    t = json.loads((root / "tables" / "t5.json").read_text())
    del t["rows"][0]["command"]
    (root / "tables" / "t5.json").write_text(json.dumps(t))
    with pytest.raises(SummaryError, match=r"t5.json row 0 \(ours\): missing field\(s\) command"):
        build(root=str(root), page=str(tmp_path / "results.md"), figures=False)
    t["rows"][0]["command"] = "c"
    t["rows"][0]["cells"][1] = dict(file="missing.json", key="success")
    (root / "tables" / "t5.json").write_text(json.dumps(t))
    with pytest.raises(SummaryError, match="no file .*missing.json"):
        build(root=str(root), page=str(tmp_path / "results.md"), figures=False)


def test_docs_results_md_is_the_reports_output_for_the_committed_summaries():
    import glob
    import os

    from policies.results_page import build_all

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    cwd = os.getcwd()
    os.chdir(root)
    try:
        pages = build_all(figures=False)
        stale = set(glob.glob("docs/results/details/*.md")) - set(pages)
    finally:
        os.chdir(cwd)
    assert not stale, f"pages of tables that are gone: {sorted(stale)}: run python -m policies.report"
    for path, text in pages.items():
        with open(os.path.join(root, path)) as f:
            assert f.read() == text, f"{path} is out of date: run python -m policies.report"


def test_the_front_page_shows_the_front_rows_and_each_table_page_every_row(tmp_path):
    import pytest

    from policies.results_page import SummaryError, build_all

    root = tmp_path / "results"
    _fixture(root)
    for seed, k in enumerate((90, 79, 81)):
        (root / f"s{seed}.json").write_text(
            json.dumps(dict(successes=k, episodes=100, seeds=list(range(1000, 1100)), avg_decisions=2.0))
        )
    late = dict(successes=5, episodes=10, seeds=list(range(1100, 1110)), avg_decisions=13.0)
    (root / "late.json").write_text(json.dumps(late))
    t = json.loads((root / "tables" / "t5.json").read_text())
    t["rows"][0]["front"] = True
    t["rows"][0]["flag"] = "a caveat only the table's page prints"
    t["summary"] = "What the table shows."
    t["rows"].append(
        dict(
            method="three seeds",
            command="c",
            source="s",
            front=True,
            cells=[
                dict(per_seed=["s0.json", "s1.json", "s2.json"]),
                dict(pool=["s0.json", "late.json"], note_from=["avg_decisions", "{:.1f} decisions"]),
            ],
        )
    )
    (root / "tables" / "t5.json").write_text(json.dumps(t))
    pages = build_all(root=str(root), page=str(tmp_path / "results.md"), figures=False)
    front, details = pages[str(tmp_path / "results.md")], pages[str(root / "details" / "t5.md")]
    assert "**ours: ours**" in front and "**ours: model**" not in front  # the unmarked row is on the table's page only
    assert "**ours: model**" in details and "a caveat only the table's page prints" in details
    assert "a caveat only" not in front and "What the table shows." in front and "(1 not shown here)" in front
    assert "median 81% [72, 87] of 3 training seeds (90 / 79 / 81%)" in front  # the median seed's interval
    assert "86% [79, 92] (95/110)" in front  # two runs of disjoint seeds pooled
    assert "3.0 decisions" in front  # a pooled note is the episodes' mean: (100 * 2 + 10 * 13) / 110
    t["rows"][-1]["cells"][1] = dict(pool=["s0.json", "s1.json"])
    (root / "tables" / "t5.json").write_text(json.dumps(t))
    with pytest.raises(SummaryError, match="seed 1000 is in both s0.json and s1.json"):
        build_all(root=str(root), page=str(tmp_path / "results.md"), figures=False)


def test_the_headline_names_its_rows_by_method_so_added_rows_move_nothing(tmp_path):
    import pytest

    from policies.results_page import SummaryError, headline

    root = tmp_path / "results"
    _fixture(root)
    page = json.loads((root / "page.json").read_text())
    page["headline"] = [dict(label="planning", table="s1-t5", study_row=0, row="ours", col=0)]
    (root / "page.json").write_text(json.dumps(page))
    before = headline(str(root))
    assert "| planning | 70% | 95% [76, 99] (19/20), 3 it | 1000-1019 |" in before
    t = json.loads((root / "tables" / "t5.json").read_text())
    t["rows"].insert(0, dict(method="a new row", command="c", source="s", cells=[dict(text="1%"), dict(text="2%")]))
    (root / "tables" / "t5.json").write_text(json.dumps(t))
    assert headline(str(root)) == before
    page["headline"][0]["row"] = "nobody"
    (root / "page.json").write_text(json.dumps(page))
    with pytest.raises(SummaryError, match="headline 'planning': table 's1-t5' has 0 rows named 'nobody'"):
        headline(str(root))


def test_a_training_curve_without_a_known_metric_is_an_error_naming_the_file(tmp_path):
    import pytest

    from policies.results_page import SummaryError, figure_training

    (tmp_path / "training").mkdir()
    (tmp_path / "training" / "odd.jsonl").write_text(json.dumps(dict(step=10, val_loss=0.1)) + "\n")
    with pytest.raises(SummaryError, match="odd.jsonl: no validation metric"):
        figure_training(str(tmp_path), str(tmp_path / "curves.png"))


def test_help_prints_the_usage_and_an_unknown_option_is_an_error_naming_it(capsys):
    assert report.main(["bc", "--help"]) == 0
    assert "python -m policies.report bc" in capsys.readouterr().out
    assert report.main(["bc", "--eval-roots", "runs/eval/x", "runs/bc_train/y"]) == 2
    assert "unknown option --eval-roots" in capsys.readouterr().err
    assert report.main(["--chek"]) == 2
    assert "unknown option --chek" in capsys.readouterr().err
    assert report.main(["evaluation", "--eval-root", "x", "y.json"]) == 2
    assert "unknown option --eval-root" in capsys.readouterr().err
