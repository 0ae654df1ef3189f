"""`rlhp report`: scores checked by hand, and figures and tables from real tiny runs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlhp.cli import main
from rlhp.core.errors import RlhpError
from rlhp.experiments.report import (
    TABLE_COLUMNS,
    find_runs,
    improvement,
    intervals,
    make_report,
    score_panels,
    variant_of,
)

HEADER = "env_steps,labels_used,true_return_mean,true_return_std,wall_seconds\n"


def write_run(root: Path, name: str, curve: list[tuple[int, float]], **summary) -> Path:
    """A run directory as `rlhp train` leaves it (the two files the report reads)."""
    run = root / name
    run.mkdir(parents=True)
    rows = "".join(f"{s},0,{r},0.0,1.0\n" for s, r in curve)
    (run / "evaluations.csv").write_text(HEADER + rows)
    base = {
        "env": "Task-v0",
        "algo": "ppo",
        "reward": "learned",
        "seed": 0,
        "teacher": "oracle",
        "selection": "disagreement",
        "ablation": None,
        "labels_budget": 700,
        "env_steps": curve[-1][0],
        "labels_used": 700,
        "true_return": curve[-1][1],
        "random_return": 10.0,
        "wall_seconds": 120.0,
        "env_steps_per_second": 1000.0,
        "reward_val_accuracy": 0.8,
        "reward_true_correlation": 0.9,
    }
    (run / "summary.json").write_text(json.dumps({**base, **summary}))
    return run


@pytest.mark.slow
def test_normalised_score_by_hand(tmp_path: Path) -> None:
    true = {"reward": "true", "labels_budget": 0, "reward_val_accuracy": None}
    write_run(tmp_path, "t0", [(0, 10.0), (100, 100.0)], **true)
    write_run(tmp_path, "t1", [(0, 10.0), (100, 120.0)], seed=1, **true)
    write_run(tmp_path, "f0", [(0, 10.0), (50, 40.0), (100, 60.0)])
    write_run(tmp_path, "f1", [(0, 10.0), (100, 80.0)], seed=1)
    write_run(tmp_path, "a0", [(0, 10.0), (100, 65.0)], ablation="target")
    # Unfinished: an evaluations.csv without summary.json is left out.
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "evaluations.csv").write_text(HEADER + "10,0,1.0,0.0,1.0\n")

    result = make_report([tmp_path], tmp_path / "report")
    assert result.n_runs == 5 and result.unfinished == [(tmp_path / "half").resolve()]
    rows = {r["variant"]: r for r in result.rows}
    # R_true = mean(100, 120) = 110, R_random = 10: scores (60−10)/100 and (80−10)/100.
    assert rows["true"]["normalised_score_mean"] == pytest.approx(1.0)
    assert rows["full"]["normalised_score_mean"] == pytest.approx(0.6)
    assert rows["full"]["normalised_score_std"] == pytest.approx(0.1)
    assert rows["target"]["normalised_score_mean"] == pytest.approx(0.55)
    assert rows["full"]["wall_minutes_mean"] == pytest.approx(2.0)
    assert [r["variant"] for r in result.rows] == ["true", "full", "target"]

    with result.table_csv.open() as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == TABLE_COLUMNS
    assert table[0]["labels"] == "" and table[1]["labels"] == "700"
    md = result.table_md.read_text()
    assert "| Task-v0 | 100 | full | 700 | 2 | 70.0 ± 10.0 | 0.60 ± 0.10 |" in md
    assert all(p.exists() and p.stat().st_size > 1000 for p in result.figures)


def test_the_probability_that_the_full_method_does_better_by_hand(tmp_path: Path, capsys) -> None:
    true = {"reward": "true", "labels_budget": 0, "reward_val_accuracy": None}
    write_run(tmp_path, "t0", [(0, 10.0), (100, 110.0)], **true)
    for seed, final in enumerate((60.0, 80.0, 90.0)):  # scores 0.5, 0.7, 0.8
        write_run(tmp_path, f"f{seed}", [(0, 10.0), (100, final)], seed=seed)
    for seed, final in enumerate((70.0, 40.0, 30.0)):  # 0.6, 0.3, 0.2
        write_run(tmp_path, f"o{seed}", [(0, 10.0), (100, final)], seed=seed,
                  ablation="no-online-queries")  # fmt: skip
    # Of the 9 pairs of runs the full method wins 8 (0.5 loses to 0.6).
    assert improvement([0.5, 0.7, 0.8], [0.6, 0.3, 0.2])[0] == pytest.approx(8 / 9)
    assert improvement([1.0, 2.0], [2.0, 3.0])[0] == pytest.approx(0.5 / 4)  # a tie is half
    p, low, high = improvement([0.5, 0.7, 0.8], [0.6, 0.3, 0.2], reps=2000)
    assert 0.0 <= low <= p <= high == 1.0
    result = make_report([tmp_path], tmp_path / "r", versus="full")
    md = result.table_md.read_text()
    assert "### Probability that full does better" in md
    line = next(x for x in md.splitlines() if "no-online-queries |" in x and "0.89 [" in x)
    assert line.startswith("| Task-v0 | 100 | 700 labels | 700 labels, no-online-queries |")
    with (tmp_path / "r" / "improvement.csv").open() as f:
        assert [r["other"] for r in csv.DictReader(f)] == ["700 labels, no-online-queries"]
    with pytest.raises(RlhpError, match="--versus nothing: no runs of that variant"):
        make_report([tmp_path], tmp_path / "r2", versus="nothing")
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r3"), "--versus", "full"]) == 0
    assert "Probability that full does better" in capsys.readouterr().out


@pytest.mark.slow
def test_a_peer_measured_on_another_task_version_does_not_move_the_scale(tmp_path: Path) -> None:
    # The baseline measured R_random = 10 on its task; a peer on another version saw 110.
    write_run(tmp_path, "t0", [(0, 10.0), (100, 110.0)], reward="true", labels_budget=0)
    write_run(tmp_path, "f0", [(0, 10.0), (100, 60.0)])
    write_run(tmp_path, "p0", [(0, 10.0), (100, 35.0)], variant="imitation", random_return=110.0)
    rows = {r["variant"]: r for r in make_report([tmp_path], tmp_path / "r").rows}
    assert rows["full"]["normalised_score_mean"] == pytest.approx(0.5)
    assert rows["imitation"]["normalised_score_mean"] == pytest.approx(0.25)


def test_runs_without_the_correlation_column_get_no_correlation_figure(tmp_path: Path) -> None:
    write_run(tmp_path, "a", [(100, 50.0), (200, 80.0)])
    runs, _ = find_runs([tmp_path])
    assert len(runs[0].curve) == 2 and len(runs[0].reward_curve) == 0
    result = make_report([tmp_path], tmp_path / "report")
    assert not any(p.name.startswith("reward_correlation") for p in result.figures)
    # A curve with the column (empty where an evaluation had no r̂) is read where it has numbers.
    run = write_run(tmp_path, "b", [(100, 50.0), (200, 80.0)])
    (run / "evaluations.csv").write_text(
        HEADER.strip() + ",reward_true_correlation\n100,0,50.0,0.0,1.0,\n200,0,80.0,0.0,1.0,0.25\n"
    )
    runs, _ = find_runs([run])
    assert runs[0].reward_curve.tolist() == [[200.0, 0.25]]
    result = make_report([tmp_path], tmp_path / "report")
    assert (tmp_path / "report" / "reward_correlation.png").stat().st_size > 0


def test_no_baseline_means_no_score(tmp_path: Path) -> None:
    write_run(tmp_path, "f0", [(0, 1.0), (100, 60.0)])
    row = make_report([tmp_path], tmp_path / "r").rows[0]
    assert row["normalised_score_mean"] != row["normalised_score_mean"]  # NaN
    assert "| — |" in (tmp_path / "r" / "scores.md").read_text()


def test_baseline_below_random_gives_no_score(tmp_path: Path) -> None:
    write_run(tmp_path, "t0", [(0, 10.0), (100, 5.0)], reward="true", labels_budget=0)
    write_run(tmp_path, "f0", [(0, 10.0), (100, 60.0)])
    rows = make_report([tmp_path], tmp_path / "r").rows
    assert all(r["normalised_score_mean"] != r["normalised_score_mean"] for r in rows)


def test_variant_names_from_summaries() -> None:
    assert variant_of({"reward": "true"}) == "true"
    assert variant_of({"reward": "learned", "ablation": "no-ensemble"}) == "no-ensemble"
    assert variant_of({"reward": "learned", "selection": "random"}) == "selection:random"
    assert variant_of({"reward": "learned", "teacher": "stoc"}) == "teacher:stoc"
    assert variant_of({"reward": "learned", "selection": "disagreement"}) == "full"
    assert variant_of({"variant": "imitation", "reward": "learned"}) == "imitation"


def test_report_errors(tmp_path: Path) -> None:
    with pytest.raises(RlhpError, match="no finished runs"):
        make_report([tmp_path], tmp_path / "r")
    assert main(["report", str(tmp_path / "missing")]) == 2


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two real tiny `rlhp train` runs, on the true and on a learned reward."""
    root = tmp_path_factory.mktemp("runs")
    base = ["--env", "InvertedPendulum-v5", "--steps", "2000", "--sync", "--no-progress"]
    base += ["--eval-every", "1000"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "rlhp.cli", "train", *base, *extra, "--run-dir", str(root / n)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for n, extra in [("true", ["--reward", "true"]), ("full", ["--labels", "20"])]
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    return root


@pytest.mark.slow
def test_report_of_real_runs(real_runs: Path, tmp_path: Path, capsys) -> None:
    runs, _ = find_runs([real_runs])
    assert {r.variant for r in runs} == {"true", "full"}
    assert all(len(r.curve) >= 2 for r in runs)
    # r̂'s correlation on the policy's states, at each evaluation of the learned run only.
    reward_curves = {r.variant: r.reward_curve for r in runs}
    assert len(reward_curves["true"]) == 0
    assert np.array_equal(
        reward_curves["full"][:, 0], next(r for r in runs if r.variant == "full").curve[:, 0]
    )
    assert np.all(np.abs(reward_curves["full"][:, 1]) <= 1.0)
    out = tmp_path / "report"
    assert main(["report", str(real_runs), "--out", str(out), "--title", "tiny"]) == 0
    assert "2 runs; wrote" in capsys.readouterr().out
    for name in ("learning_curves.png", "learning_curves.svg", "scores.csv", "scores.md",
                 "reward_correlation.png"):  # fmt: skip
        assert (out / name).stat().st_size > 0
    assert (out / "learning_curves.svg").read_text().lstrip().startswith("<?xml")
    with (out / "scores.csv").open() as f:
        rows = {r["variant"]: r for r in csv.DictReader(f)}
    assert rows["true"]["normalised_score_mean"] == "1.0"
    assert rows["full"]["labels"] == "20" and float(rows["full"]["labels_used_mean"]) > 0
    assert float(rows["full"]["env_steps_per_second_mean"]) > 0


@pytest.mark.slow
def test_iqm_and_stratified_bootstrap_intervals_in_the_tables(tmp_path: Path) -> None:
    """Scores by hand: random 10, true 110, so a return of 10 + 100·s scores s. Task A's four
    learned seeds score 0, 0.2, 0.6 and 1.0: IQM (middle two) 0.4, mean 0.45."""
    true = {"reward": "true", "labels_budget": 0}
    for task, scores in (("A-v0", [0.0, 0.2, 0.6, 1.0]), ("B-v0", [0.5, 0.5, 0.5, 0.9])):
        write_run(tmp_path, f"{task}-t", [(0, 10.0), (100, 110.0)], env=task, **true)
        for seed, s in enumerate(scores):
            curve = [(0, 10.0), (100, 10.0 + 100 * s)]
            write_run(tmp_path, f"{task}-f{seed}", curve, env=task, seed=seed)
    result = make_report([tmp_path], tmp_path / "report", reps=2_000)
    rows = {(r["task"], r["variant"]): r for r in result.rows}
    a = rows[("A-v0", "full")]
    assert a["normalised_score_iqm"] == pytest.approx(0.4)
    assert a["normalised_score_mean"] == pytest.approx(0.45)
    assert 0.0 <= a["iqm_ci_low"] < 0.4 < a["iqm_ci_high"] <= 1.0
    b = rows[("B-v0", "full")]
    assert b["normalised_score_iqm"] == pytest.approx(0.5)  # the outlier 0.9 is trimmed
    with (tmp_path / "report" / "aggregate.csv").open() as f:
        (agg,) = list(csv.DictReader(f))
    # Over both tasks: 0, 0.2 | 0.5, 0.5, 0.5, 0.6 | 0.9, 1.0 → IQM 0.525.
    assert (agg["variant"], agg["tasks"], agg["runs_per_task"]) == ("full", "2", "4")
    assert float(agg["iqm"]) == pytest.approx(0.525)
    assert float(agg["mean"]) == pytest.approx((0.45 * 4 + 0.6 * 4) / 8)
    assert float(agg["iqm_ci_low"]) <= 0.525 <= float(agg["iqm_ci_high"])
    text = (tmp_path / "report" / "scores.md").read_text()
    assert "0.40 [" in text and "### Over all tasks" in text
    assert (tmp_path / "report" / "scores_vs_labels.png").stat().st_size > 10_000
    # The same seed gives the same interval.
    again = make_report([tmp_path], tmp_path / "again", reps=2_000)
    assert [r["iqm_ci_low"] for r in again.rows] == [r["iqm_ci_low"] for r in result.rows]


@pytest.mark.slow
def test_labels_to_reach_the_goal(tmp_path: Path, capsys) -> None:
    """Scores s by hand (random 10, true 110): `full` scores 0.5, 0.95, 0.85, 0.92 at 100, 200,
    350 and 700 labels; 200 reaches 0.9 but 350 falls below it, so 0.9 takes 700 labels and 0.8
    takes 200. `target` never reaches 0.9; one budget alone (`no-ensemble`) gives no row."""
    true = {"reward": "true", "labels_budget": 0}
    write_run(tmp_path, "t", [(0, 10.0), (100, 110.0)], **true)
    grid = {"full": [0.5, 0.95, 0.85, 0.92], "target": [0.2, 0.4, 0.6, 0.7]}
    for variant, scores in grid.items():
        ablation = None if variant == "full" else variant
        for labels, s in zip((100, 200, 350, 700), scores, strict=True):
            curve = [(0, 10.0), (100, 10.0 + 100 * s)]
            write_run(tmp_path, f"{variant}-{labels}", curve, labels_budget=labels,
                      ablation=ablation)  # fmt: skip
    write_run(tmp_path, "ne", [(0, 10.0), (100, 110.0)], ablation="no-ensemble")
    result = make_report([tmp_path], tmp_path / "r9", reps=200)
    with (tmp_path / "r9" / "labels_to_goal.csv").open() as f:
        rows = {r["variant"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"full", "target"}
    assert rows["full"]["labels_to_goal_iqm"] == "700" == rows["full"]["labels_to_goal_mean"]
    assert rows["target"]["labels_to_goal_iqm"] == ""
    text = result.table_md.read_text()
    assert "### Labels to reach 0.9" in text
    assert "| Task-v0 | 100 | target | 100: 0.20, 200: 0.40, 350: 0.60, 700: 0.70 | > 700 |" in text
    make_report([tmp_path], tmp_path / "r8", reps=200, goal=0.8)
    with (tmp_path / "r8" / "labels_to_goal.csv").open() as f:
        rows = {r["variant"]: r for r in csv.DictReader(f)}
    assert rows["full"]["labels_to_goal_iqm"] == "200"
    assert main(["report", str(tmp_path), "--goal", "0", "--out", str(tmp_path / "r0")]) == 2
    assert "--goal is a normalised score" in capsys.readouterr().err
    assert not (tmp_path / "r0").exists()


def test_the_all_tasks_panel_keeps_only_budgets_every_task_has(tmp_path: Path) -> None:
    true = {"reward": "true", "labels_budget": 0}
    for task in ("A-v0", "B-v0"):
        write_run(tmp_path, f"{task}-t", [(0, 10.0), (100, 110.0)], env=task, **true)
        write_run(tmp_path, f"{task}-700", [(0, 10.0), (100, 90.0)], env=task)
    write_run(tmp_path, "A-100", [(0, 10.0), (100, 50.0)], env="A-v0", labels_budget=100)
    result = make_report([tmp_path], tmp_path / "r", reps=200)
    with (tmp_path / "r" / "aggregate.csv").open() as f:
        aggregate = [{**r, "tasks": int(r["tasks"])} for r in csv.DictReader(f)]
    panels = score_panels(result.rows, aggregate)
    assert [title for title, _, _ in panels] == [
        "A-v0 (100 steps)",
        "B-v0 (100 steps)",
        "all tasks",
    ]
    assert [r["labels"] for r in panels[0][1]] == [100, 700]
    assert [r["labels"] for r in panels[2][1]] == ["700"]  # 100 is A's alone


def test_intervals_over_several_tasks_do_not_depend_on_numpys_global_state() -> None:
    scores = np.array([[0.1, 0.5], [0.7, 0.9], [1.2, 0.3]])  # 3 runs × 2 tasks
    np.random.seed(5)
    first = intervals(scores, reps=2_000)
    np.random.seed(7)
    after = np.random.random()
    np.random.seed(7)
    assert intervals(scores, reps=2_000) == first
    assert np.random.random() == after, "the global generator is given back as it was"


@pytest.mark.slow
def test_each_algorithm_is_scored_against_its_own_true_reward_runs(tmp_path: Path) -> None:
    # PPO's baseline reaches 110, SAC's 210: a SAC run at 110 is at 0.5 of its own agent's.
    true = {"reward": "true", "labels_budget": 0, "reward_val_accuracy": None}
    write_run(tmp_path, "t0", [(0, 10.0), (100, 110.0)], **true)
    write_run(tmp_path, "ts0", [(0, 10.0), (100, 210.0)], variant="true-sac", algo="sac", **true)
    write_run(tmp_path, "f0", [(0, 10.0), (100, 60.0)])
    write_run(tmp_path, "p0", [(0, 10.0), (100, 110.0)], variant="pebble", algo="sac")
    write_run(tmp_path, "a0", [(0, 10.0), (100, 35.0)], variant="a2c", algo="a2c")
    result = make_report([tmp_path], tmp_path / "r")
    rows = {r["variant"]: r for r in result.rows}
    assert rows["full"]["normalised_score_mean"] == pytest.approx(0.5)
    assert rows["pebble"]["normalised_score_mean"] == pytest.approx(0.5)
    assert rows["true-sac"]["normalised_score_mean"] == pytest.approx(1.0)
    # No A2C baseline: the task's `true` one.
    assert rows["a2c"]["normalised_score_mean"] == pytest.approx(0.25)


def test_rename_joins_two_variants_into_one_curve(tmp_path: Path, capsys) -> None:
    """A sweep that named 700 labels `wide` and the smaller budgets `half` gives two lines with
    one budget and three: no labels-to-goal row for `wide`, and `half` falls below 0.9 at its
    largest budget (0.5, 0.95, 0.85 by hand). `--rename wide=half` makes one line of four
    budgets, the fourth at 0.92, so 0.9 takes 700 labels."""
    write_run(tmp_path, "t", [(0, 10.0), (100, 110.0)], reward="true", labels_budget=0)
    for labels, s, variant in ((100, 0.5, "half"), (200, 0.95, "half"), (350, 0.85, "half"),
                               (700, 0.92, "wide")):  # fmt: skip
        run = write_run(tmp_path, f"{variant}-{labels}", [(0, 10.0), (100, 10.0 + 100 * s)],
                        labels_budget=labels)  # fmt: skip
        (run / "cell.json").write_text(json.dumps({"variant": variant}))

    def to_goal(out: str) -> dict[str, dict[str, str]]:
        with (tmp_path / out / "labels_to_goal.csv").open() as f:
            return {r["variant"]: r for r in csv.DictReader(f)}

    make_report([tmp_path], tmp_path / "apart", reps=200)
    assert set(to_goal("apart")) == {"half"}
    assert to_goal("apart")["half"]["labels_to_goal_iqm"] == ""
    args = ["report", str(tmp_path), "--rename", "wide=half", "--bootstrap-reps", "200"]
    assert main([*args, "--out", str(tmp_path / "joined")]) == 0
    joined = to_goal("joined")
    assert set(joined) == {"half"} and joined["half"]["labels_to_goal_iqm"] == "700"
    assert "700: 0.92" in (tmp_path / "joined" / "scores.md").read_text()
    # A name no run has is a one-line error, and no report is written.
    capsys.readouterr()
    assert main([*args[:2], "--rename", "wdie=half", "--out", str(tmp_path / "typo")]) == 2
    err = capsys.readouterr().err
    assert "--rename: no run has variant 'wdie'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "typo").exists()
    with pytest.raises(SystemExit):
        main([*args[:2], "--rename", "wide", "--out", str(tmp_path / "bad")])
    assert "expected OLD=NEW" in capsys.readouterr().err


def test_a_table_of_runs_from_several_machines_says_so(tmp_path: Path, capsys) -> None:
    """Runs that recorded one machine give no Machines section; one run from another CPU adds
    it, with each machine's run count per task, the runs that recorded none, and a note on
    the command line."""
    here = {"cpu": "AMD EPYC", "torch": "2.13.0+cpu", "torch_cpu_capability": "AVX512",
            "python": "3.11.9"}  # fmt: skip
    write_run(tmp_path, "t0", [(0, 10.0), (100, 110.0)], reward="true", machine=here)
    write_run(tmp_path, "l0", [(0, 10.0), (100, 100.0)], machine=here)
    write_run(tmp_path, "old", [(0, 10.0), (100, 90.0)], seed=1)
    make_report([tmp_path], tmp_path / "one", reps=200)
    assert "Machines" not in (tmp_path / "one" / "scores.md").read_text()

    other = {**here, "cpu": "Intel Xeon", "torch_cpu_capability": "AVX2"}
    write_run(tmp_path, "l1", [(0, 10.0), (100, 100.0)], seed=2, machine=other)
    capsys.readouterr()
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "two"),
                 "--bootstrap-reps", "200"]) == 0  # fmt: skip
    assert "more than one machine" in capsys.readouterr().out
    text = (tmp_path / "two" / "scores.md").read_text()
    section = text.split("### Machines", 1)[1]
    assert "2 machines" in section
    assert "- AMD EPYC, torch 2.13.0+cpu (AVX512), Python 3.11.9: Task-v0 100: 2" in section
    assert "- Intel Xeon, torch 2.13.0+cpu (AVX2), Python 3.11.9: Task-v0 100: 1" in section
    assert "- not recorded: 1 run(s)" in section


def test_a_persons_time_is_measured_where_the_page_timed_it_and_modelled_elsewhere(tmp_path):
    import shutil

    from rlhp.core.judgements import Judgement
    from rlhp.experiments.human_time import SECONDS_PER_PAIR, answer_seconds, run_human_time
    from rlhp.store import Store

    assert answer_seconds(2) == SECONDS_PER_PAIR == 4.0 and answer_seconds(4) == 10.0
    data = Path(__file__).parent / "data" / "v2-store"
    shutil.copytree(data, tmp_path / "v2")
    before = (tmp_path / "v2" / "rlhp.sqlite").read_bytes()
    old = run_human_time(tmp_path / "v2")  # 5 pairs and a ranking of 3, none timed
    assert (old.measured, old.modelled) == (0, 6)
    assert old.seconds == pytest.approx(5 * 4.0 + 7.0) and old.measured_seconds == 0
    assert (tmp_path / "v2" / "rlhp.sqlite").read_bytes() == before, "read, not migrated"
    from rlhp.envs.presets import get_preset
    from segment_helpers import step_segment

    env = get_preset("Pendulum-v1").make_env()
    env.reset(seed=0)
    segments = [step_segment(env, 5, env_step=5 * k) for k in range(4)]
    env.close()
    with Store(tmp_path / "v3") as store:
        ids = store.add_segments(segments)
        q = store.add_queries([(ids[0], ids[1]), (ids[2], ids[3])], None, "random", 0)
        store.add_label(q[0], Judgement.from_answer("left"), "ann", seconds=2.5)
        store.add_label(q[1], Judgement.from_answer("right"), "ann")
        # Queries that ask for more cost more: moments 2 s a clip, ratings 2 s a clip.
        (marks,) = store.add_queries([(ids[0], ids[2])], None, "r", 0, asks=["pairs", "moments"])
        store.add_label(marks, Judgement.from_answer("left"), "ann")
        (rates,) = store.add_queries([(ids[1], ids[3])], None, "r", 0, asks=["ratings"])
        store.add_label(rates, Judgement.cannot_tell(), "ann")
    now = run_human_time(tmp_path / "v3")
    assert (now.measured, now.modelled, now.measured_seconds) == (1, 3, 2.5)
    assert now.seconds == pytest.approx(2.5 + 4.0 + (4.0 + 2 * 2.0) + 2 * 2.0)
    assert answer_seconds(2, ["pairs", "moments", "ratings"]) == 12.0
    assert run_human_time(tmp_path / "nothing") is None
    # A run archived without its store: its labels costed from its summary and config.
    kept = tmp_path / "archived"
    kept.mkdir()
    (kept / "summary.json").write_text('{"labels_used": 117}')
    (kept / "config.json").write_text('{"clips_per_query": 2, "feedback": "pairs,moments"}')
    archived = run_human_time(kept)
    assert (archived.measured, archived.modelled) == (0, 117)
    assert archived.seconds == pytest.approx(117 * 8.0)
    (kept / "config.json").write_text('{"clips_per_query": "two"}')
    assert run_human_time(kept) is None
