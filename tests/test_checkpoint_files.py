"""Checkpoints that load without running code, and the pickled ones of earlier rlhp behind --trust.

A checkpoint holds JSON, NumPy arrays (read with ``allow_pickle=False``) and tensors (read with
``torch.load(weights_only=True)``). A checkpoint an earlier rlhp wrote holds SB3's pickle files;
one whose ``policy.zip`` carries a payload (a pickle that creates a file when loaded) is loaded
only under ``--trust``, and the payload shows whether it was.
"""

from __future__ import annotations

import base64
import json
import shutil
import sqlite3
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from rlhp.cli import main
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.loop.plan import plan_run
from rlhp.loop.run import Run, train

DATA = Path(__file__).parent / "data"


def readable_without_code(path: Path) -> None:
    """Read ``path`` by a reader that refuses pickled objects; raise if it does not read."""
    if path.suffix == ".json" or path.name == "LATEST":
        json.loads(path.read_text()) if path.suffix == ".json" else path.read_text()
    elif path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            for name in data.files:
                data[name]
    elif path.suffix == ".pt":
        torch.load(path, weights_only=True)
    else:
        raise AssertionError(f"{path.name}: a file of no known pickle-free kind")


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "algo"), [("Hopper-v5", "ppo"), ("Pendulum-v1", "sac")])
def test_a_checkpoint_is_json_arrays_and_tensors_and_loads_as_it_was(tmp_path, env_id, algo):
    """Hopper's PPO runs under VecNormalize, SAC keeps a replay buffer: every file of their
    checkpoints reads without unpickling, and the run resumes to the same agent."""
    import rlhp

    cfg = TrainConfig(env_id=env_id, algo=algo, steps=1_024, labels=20, sync=True,
                      progress=False, tensorboard=False, eval_every=100_000, eval_episodes=1,
                      final_eval_episodes=1, run_dir=str(tmp_path / "run"))  # fmt: skip
    run = Run(plan_run(cfg))
    run.execute()
    (ckpt,) = sorted((tmp_path / "run" / "checkpoints").glob("step-*"))
    names = {p.name for p in ckpt.iterdir()}
    assert not {n for n in names if n.endswith((".pkl", ".zip"))}, names
    assert {"agent.pt", "agent.json"} <= names
    for path in ckpt.iterdir():
        readable_without_code(path)

    resumed = Run(plan_run(cfg, resume=True))
    try:
        assert resumed.agent.num_timesteps == run.agent.num_timesteps
        live, back = run.agent.get_parameters(), resumed.agent.get_parameters()
        assert live.keys() == back.keys()
        for name, state in live["policy"].items():
            assert torch.equal(state, back["policy"][name]), name
        if algo == "sac":
            assert "replay.npz" in names
            for field in ("observations", "actions", "rewards"):
                np.testing.assert_array_equal(
                    getattr(run.agent.replay_buffer, field),
                    getattr(resumed.agent.replay_buffer, field),
                )
            assert resumed.agent.replay_buffer.pos == run.agent.replay_buffer.pos
            assert torch.equal(resumed.agent.log_ent_coef, run.agent.log_ent_coef)
        else:
            assert "normalizer.npz" in names
            np.testing.assert_array_equal(
                resumed.train_env.obs_rms.mean, run.train_env.obs_rms.mean
            )
            assert resumed.train_env.obs_rms.count == run.train_env.obs_rms.count
    finally:
        resumed.store.close()

    loaded = rlhp.load(tmp_path / "run")
    obs = np.stack([run.preset.make_env().observation_space.sample() for _ in range(5)])
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True), run.act(obs))


@pytest.mark.slow
def test_a_checkpoint_that_does_not_fit_the_run_is_refused_with_the_reason(tmp_path, capsys):
    cfg = TrainConfig(env_id="Pendulum-v1", steps=800, labels=10, sync=True, progress=False,
                      tensorboard=False, eval_every=100_000, final_eval_episodes=1,
                      run_dir=str(tmp_path / "run"))  # fmt: skip
    train(cfg)
    (ckpt,) = sorted((tmp_path / "run" / "checkpoints").glob("step-*"))
    saved = torch.load(ckpt / "agent.pt", weights_only=True)
    first = next(iter(saved["params"]["policy"]))
    saved["params"]["policy"][first] = torch.zeros(3, 3)
    torch.save(saved, ckpt / "agent.pt")
    with pytest.raises(RlhpError, match="agent.pt does not fit this run's networks"):
        __import__("rlhp").load(tmp_path / "run")
    (ckpt / "agent.json").write_text('{"algo": "SAC"}')
    code = main(["evaluate", str(tmp_path / "run"), "--episodes", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "agent.json is of a 'SAC' agent" in err, err


class Payload:
    """A pickle that opens (creates) ``path`` when it is loaded: stands for any code at all."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def booby_trapped_v1_run(tmp_path: Path) -> tuple[Path, Path]:
    """The version-1 run of tests/data, its policy.zip carrying a payload in its data."""
    import cloudpickle

    run_dir = tmp_path / "theirs"
    shutil.copytree(DATA / "v1-run-killed", run_dir)
    marker = tmp_path / "their-code-ran"
    policy = run_dir / "checkpoints" / "step-0000004000" / "policy.zip"
    with zipfile.ZipFile(policy) as old:
        members = {name: old.read(name) for name in old.namelist()}
    data = json.loads(members["data"])
    data["payload"] = {
        ":type:": "<class 'object'>",
        ":serialized:": base64.b64encode(cloudpickle.dumps(Payload(marker))).decode(),
    }
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(policy, "w") as new:
        for name, raw in members.items():
            new.writestr(name, raw)
    return run_dir, marker


def test_a_pickled_checkpoint_is_refused_without_trust_and_runs_nothing(tmp_path, capsys):
    run_dir, marker = booby_trapped_v1_run(tmp_path)
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    for argv in (
        ["evaluate", str(run_dir), "--episodes", "1"],
        ["video", str(run_dir), "--seconds", "0.1"],
        ["demos", str(run_dir), "--episodes", "1", "--out", str(tmp_path / "d.npz")],
        ["train", "--env", "Pendulum-v1", "--resume", "--run-dir", str(run_dir)],
    ):
        code = main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2, argv
        assert "pickle" in err[-1] and "--trust" in err[-1], (argv, err)
        assert not marker.exists(), argv
    with pytest.raises(RlhpError, match="trust=True"):
        __import__("rlhp").load(run_dir)
    assert not marker.exists()
    after = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    assert after == before  # the store not migrated, nothing written or set aside
    assert not (tmp_path / "d.npz").exists()


def test_with_trust_a_pickled_checkpoint_loads_as_before(tmp_path, capsys):
    """--trust loads SB3's pickles (here the payload runs: the test above can fail)."""
    run_dir, marker = booby_trapped_v1_run(tmp_path)
    code = main(["evaluate", str(run_dir), "--episodes", "1", "--json", "--trust"])
    assert code == 0, capsys.readouterr().err
    assert len(json.loads(capsys.readouterr().out)["episodes"]) == 1
    assert marker.exists()


@pytest.mark.slow
def test_a_trusted_resume_of_a_pickled_run_goes_on_in_the_new_form(tmp_path):
    """Resumed with --trust, a run written by an earlier rlhp writes its next checkpoints
    without pickles, and afterwards opens without --trust."""
    import rlhp

    run_dir = tmp_path / "v1"
    shutil.copytree(DATA / "v1-run-killed", run_dir)
    cfg = TrainConfig(env_id="Pendulum-v1", run_dir=str(run_dir), progress=False)
    with pytest.raises(RlhpError, match="--trust"):
        train(cfg, resume=True)
    store = sqlite3.connect(f"file:{run_dir / 'rlhp.sqlite'}?mode=ro", uri=True)
    query = "SELECT value FROM meta WHERE key='schema_version'"
    assert store.execute(query).fetchone()[0] == "1"  # refused before the store was migrated
    store.close()
    summary = train(cfg, resume=True, trust=True)
    assert summary["env_steps"] == 12_000
    newest = max((run_dir / "checkpoints").glob("step-*"))
    assert (newest / "agent.pt").exists() and not (newest / "policy.zip").exists()
    assert rlhp.load(run_dir).env_steps == 12_000
