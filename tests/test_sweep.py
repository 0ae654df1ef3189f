"""`rlhp sweep`: spec parsing, and real tiny sweeps locally and on a local Ray instance."""

from __future__ import annotations

import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from rlhp.cli import main
from rlhp.core.errors import RlhpError
from rlhp.experiments.archive import KEPT_FILES, archive
from rlhp.experiments.report import make_report
from rlhp.experiments.sweep import Cell, load_spec, parse_spec, run_cell, run_sweep

TINY_ARGS = {"sync": True, "eval-every": 250}
# The sweep tests check the sweep's mechanics (resume, failed cells, Ray), not learning: a cell is
# Reacher-v5 (50-step episodes, so evaluations are cheap) for one PPO rollout.
TINY_ENV, TINY_STEPS = "Reacher-v5", 500
# The reports here check what the sweep leaves behind, not the bootstrap (tests/test_report.py).
REPS = 200


def tiny_spec(envs: dict, variants: list | None = None) -> dict:
    return {
        "name": "test",
        "envs": envs,
        "labels": [20],
        "seeds": [0],
        "variants": variants or ["true", "full"],
        "args": TINY_ARGS,
    }


def test_spec_grid_and_names() -> None:
    spec = parse_spec(
        {
            "envs": {"Hopper-v5": {"steps": 1000}, "Swimmer-v5": 2000},
            "labels": [350, 700],
            "seeds": 2,
            "variants": [True, "full", "target", "selection:random"],
            "args": {"eval_every": 500},
        }
    )
    cells = spec.cells()
    # The true-reward baseline runs once per env and seed, the others once per budget too.
    assert len(cells) == 2 * (2 + 3 * 2 * 2)
    names = {c.run_dir("OUT").as_posix() for c in cells}
    assert "OUT/Hopper-v5/true-s1" in names
    assert "OUT/Swimmer-v5/labels700-target-s0" in names
    assert "OUT/Hopper-v5/labels350-selection-random-s1" in names
    target = next(c for c in cells if c.variant == "target")
    cmd = target.command("OUT")
    assert cmd[cmd.index("--ablation") + 1] == "target"
    assert cmd[cmd.index("--eval-every") + 1] == "500"
    true = next(c for c in cells if c.variant == "true")
    assert true.labels is None and "--reward" in true.command("OUT")
    assert next(c for c in cells if c.env_id == "Swimmer-v5").steps == 2000


def test_seed_order_runs_every_cell_of_a_seed_before_the_next(tmp_path: Path, capsys) -> None:
    data = {
        "envs": {"Hopper-v5": 1000, "Swimmer-v5": 1000},
        "labels": [100, 200],
        "seeds": 3,
        "variants": ["true", "full"],
    }
    spec = parse_spec(data)
    by_spec, by_seed = spec.cells(), spec.cells("seed")
    assert sorted(by_spec, key=str) == sorted(by_seed, key=str) and len(by_seed) == 2 * 3 * 3
    assert [c.seed for c in by_seed] == [0] * 6 + [1] * 6 + [2] * 6
    assert [c for c in by_spec if c.seed == 0] == by_seed[:6]  # the spec's order within a seed
    with pytest.raises(RlhpError, match="unknown cell order"):
        spec.cells("budget")
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(json.dumps(data))
    out = str(tmp_path / "out")
    assert main(["sweep", str(spec_file), "--out", out, "--seeds", "2,0", "--order", "seed",
                 "--dry-run"]) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()[:-1]
    assert [line.split("--seed ")[1].split()[0] for line in lines] == ["0"] * 6 + ["2"] * 6
    assert main(["sweep", str(spec_file), "--out", out, "--seeds", "5", "--dry-run"]) == 2
    assert "--seeds: no seed 5 in the spec (0, 1, 2)" in capsys.readouterr().err


def test_labels_option_cuts_the_learned_cells_to_those_budgets(tmp_path: Path, capsys) -> None:
    data = {
        "envs": {"Hopper-v5": 1000},
        "labels": [100, 200],
        "seeds": 1,
        "variants": ["true", "full", {"name": "big", "args": {}, "labels": [700]}],
    }
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(json.dumps(data))

    def cells(*options: str) -> list[tuple[str, str]]:
        assert main(["sweep", str(spec_file), "--out", str(tmp_path), *options, "--dry-run"]) == 0
        lines = capsys.readouterr().out.splitlines()[:-1]
        return [(line.split("--labels ")[1].split()[0], line.split("/")[-1].split()[0])
                for line in lines]  # fmt: skip

    assert len(cells()) == 4
    assert cells("--labels", "200") == [("0", "true-s0"), ("200", "labels200-full-s0")]
    assert cells("--labels", "700,100") == [
        ("0", "true-s0"),
        ("100", "labels100-full-s0"),
        ("700", "labels700-big-s0"),
    ]
    assert main(["sweep", str(spec_file), "--labels", "350", "--dry-run"]) == 2
    assert "--labels: no budget 350 in the spec (100, 200, 700)" in capsys.readouterr().err


def test_variant_budgets_envs_and_env_placeholder() -> None:
    spec = parse_spec(
        {
            "envs": {"Hopper-v5": 1000, "Swimmer-v5": 2000},
            "labels": [350, 700],
            "variants": [
                "full",
                {"name": "demos", "labels": [350], "args": {"demos": "d/{env}.npz"}},
                {"name": "rank-4", "labels": [175], "envs": ["Swimmer-v5"]},
            ],
        }
    )
    names = sorted(c.run_dir("OUT").as_posix() for c in spec.cells())
    assert names == [
        "OUT/Hopper-v5/labels350-demos-s0",
        "OUT/Hopper-v5/labels350-full-s0",
        "OUT/Hopper-v5/labels700-full-s0",
        "OUT/Swimmer-v5/labels175-rank-4-s0",
        "OUT/Swimmer-v5/labels350-demos-s0",
        "OUT/Swimmer-v5/labels350-full-s0",
        "OUT/Swimmer-v5/labels700-full-s0",
    ]
    demos = [c for c in spec.cells() if c.variant == "demos"]
    assert [c.args[c.args.index("--demos") + 1] for c in demos] == [
        "d/Hopper-v5.npz",
        "d/Swimmer-v5.npz",
    ]


def test_a_named_true_reward_variant_is_one_baseline_per_seed() -> None:
    # YAML reads `reward: true` as a boolean: the cell must still say `--reward true`, and the
    # baseline run once per seed, not once per label budget.
    spec = parse_spec(
        yaml.safe_load(
            """
            envs: {HalfCheetah-v5: 1000}
            labels: [100, 200]
            seeds: 2
            variants: [{name: true-sac, args: {reward: true, algo: sac}}, full]
            """
        )
    )
    baselines = [c for c in spec.cells() if c.variant == "true-sac"]
    assert sorted(c.run_dir("OUT").name for c in baselines) == ["true-sac-s0", "true-sac-s1"]
    cmd = baselines[0].command("OUT")
    assert cmd[cmd.index("--reward") + 1] == "true"
    assert cmd[cmd.index("--algo") + 1] == "sac"


@pytest.mark.parametrize(
    "data, message",
    [
        ({"envs": {"Hopper-v5": {"steps": 10}}, "variants": ["nope"]}, "unknown variant"),
        ({"envs": {"Hopper-v5": {"steps": 10}}, "args": {"seed": 3}}, "spec's structure"),
        ({"envs": {"Hopper-v5": {"steps": 0}}}, "positive integer"),
        ({"envs": {"Hopper-v5": {"steps": 10}}, "labels": ["x"]}, "integers"),
        ({"envs": {"Hopper-v5": {"steps": 10}}, "seed": 1}, "unknown key"),
        ({"labels": [1]}, "needs 'envs'"),
        (
            {"envs": {"Hopper-v5": 10}, "variants": [{"name": "x", "envs": ["Ant-v5"]}]},
            "not in 'envs'",
        ),
        ({"envs": {"Hopper-v5": 10}, "variants": [{"name": "x", "labels": [0]}]}, "integers"),
        ({"envs": {"Hopper-v5": 10}, "args": {"no-such-option": 1}}, "not an option"),
        ({"envs": {"Hopper-v5": 10}, "args": {"sync": 3}}, "is a switch"),
    ],
)
def test_bad_specs_are_one_line_errors(data: dict, message: str) -> None:
    with pytest.raises(RlhpError, match=message):
        parse_spec(data)


def test_shipped_specs_parse() -> None:
    specs = Path(__file__).resolve().parent.parent / "benchmarks" / "specs"
    sizes = {p.stem: len(load_spec(p).cells()) for p in specs.glob("*.yaml")}
    assert {"paper-mujoco", "paper-ablations", "laptop"} <= set(sizes)
    # 8 tasks × (3 budgets + true baseline) × 5 seeds.
    assert sizes["paper-mujoco"] == 8 * 4 * 5


@pytest.mark.slow
def test_local_sweep_resumes_and_reports_failed_cells(tmp_path: Path, capsys) -> None:
    spec = parse_spec(
        tiny_spec({TINY_ENV: {"steps": TINY_STEPS}, "NoSuchEnv-v0": {"steps": TINY_STEPS}})
    )
    result = run_sweep(spec, tmp_path, workers=2, progress=False)
    by_env = {(o.cell.env_id, o.cell.variant): o for o in result.outcomes}
    assert len(by_env) == 4
    for variant in ("true", "full"):
        ok = by_env[TINY_ENV, variant]
        assert ok.status == "finished", ok.stderr_tail
        assert (Path(ok.run_dir) / "summary.json").exists()
        assert json.loads((Path(ok.run_dir) / "cell.json").read_text())["variant"] == variant
        bad = by_env["NoSuchEnv-v0", variant]
        assert bad.status == "failed" and bad.returncode == 2
        assert "unknown environment" in bad.stderr_tail
        assert not Path(bad.run_dir).exists()  # a run that never began leaves no directory
    assert not result.ok
    assert "cell failed: NoSuchEnv-v0" in capsys.readouterr().err
    status = json.loads((tmp_path / "sweep-status.json").read_text())
    assert "2 finished" in status["summary"] and "2 failed" in status["summary"]

    summaries = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("summary.json")}
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(json.dumps(tiny_spec({TINY_ENV: {"steps": TINY_STEPS}})))
    # The CLI re-run skips both finished cells and leaves their run directories untouched.
    assert main(["sweep", str(spec_file), "--out", str(tmp_path), "--no-progress"]) == 0
    assert "0 finished, 2 skipped" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("summary.json")} == summaries

    report = make_report([tmp_path], tmp_path / "report", reps=REPS)
    assert all(p.stat().st_size > 1000 for p in report.figures)
    variants = {r["variant"]: r for r in report.rows}
    assert set(variants) == {"true", "full"}
    assert variants["true"]["normalised_score_mean"] == pytest.approx(1.0)

    # Archived, the grid is a few small files that give the same report and, copied under a
    # fresh --out, mark the cells done.
    kept = tmp_path / "kept"
    assert main(["archive", str(tmp_path), "--to", str(kept)]) == 0
    assert "2 run(s) written" in capsys.readouterr().out
    files = sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file())
    cells = [f"{TINY_ENV}/labels20-full-s0", f"{TINY_ENV}/true-s0"]
    assert files == [f"{c}/{n}" for c in cells for n in sorted(KEPT_FILES)]
    assert sum(p.stat().st_size for p in kept.rglob("*") if p.is_file()) < 50_000
    again = make_report([kept], tmp_path / "report-kept", reps=REPS)
    assert [r["normalised_score_mean"] for r in again.rows] == [
        r["normalised_score_mean"] for r in report.rows
    ]
    second = archive([tmp_path], kept)
    assert second.unchanged and not second.copied
    fresh = tmp_path / "fresh"
    archive([kept], fresh)
    assert main(["sweep", str(spec_file), "--out", str(fresh), "--no-progress"]) == 0
    assert "0 finished, 2 skipped" in capsys.readouterr().out
    with pytest.raises(RlhpError, match="no finished runs"):
        archive([tmp_path / "report"], tmp_path / "none")


@pytest.mark.slow
def test_sweep_cli_dry_run_and_failure_exit_code(tmp_path: Path, capsys) -> None:
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(json.dumps(tiny_spec({"NoSuchEnv-v0": {"steps": 100}}, ["full"])))
    out = tmp_path / "out"
    assert main(["sweep", str(spec_file), "--out", str(out), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "[todo]" in printed and "--env NoSuchEnv-v0" in printed and "1 cells" in printed
    assert not (out / "NoSuchEnv-v0").exists()
    assert main(["sweep", str(spec_file), "--out", str(out), "--no-progress"]) == 1
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2


@pytest.mark.slow
def test_cell_file_is_written_before_the_run_starts(tmp_path: Path) -> None:
    # A run that outlives its sweep (killed to free a core) must still be classed by its
    # variant, so cell.json is there while the run is going, not only once it ends.
    cell = Cell(TINY_ENV, "full", 20, 0, TINY_STEPS, ("--sync", "--eval-every", "250"))
    run_dir = cell.run_dir(tmp_path)
    with ThreadPoolExecutor(1) as pool:
        future = pool.submit(run_cell, cell, str(tmp_path))
        seen_running = 0
        while not future.done():
            if (run_dir / "config.json").exists() and not (run_dir / "summary.json").exists():
                seen_running += 1
                assert json.loads((run_dir / "cell.json").read_text())["variant"] == "full"
            time.sleep(0.05)
        assert future.result().status == "finished"
    assert seen_running > 0


def test_partly_run_cell_is_resumed(tmp_path: Path) -> None:
    cell = Cell("InvertedPendulum-v5", "full", 20, 0, 2000)
    run_dir = cell.run_dir(tmp_path)
    assert "--resume" not in cell.command(tmp_path)
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    assert cell.command(tmp_path)[-1] == "--resume"


@pytest.mark.slow
def test_sweep_on_local_ray_instance(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        spec = parse_spec(tiny_spec({TINY_ENV: {"steps": TINY_STEPS}}))
        result = run_sweep(spec, tmp_path, ray_address="auto", progress=False)
    finally:
        ray.shutdown()
    assert [o.status for o in result.outcomes] == ["finished", "finished"], [
        o.stderr_tail for o in result.outcomes
    ]
    report = make_report([tmp_path], tmp_path / "report", reps=REPS)
    assert report.table_md.read_text().count(TINY_ENV) == 2
