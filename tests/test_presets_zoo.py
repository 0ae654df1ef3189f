"""Presets take rl-baselines3-zoo's values: per-algorithm normalisation, and the zoo's files
for any env without a preset (read as data, never executed, from rlhp's own copy of them)."""

from __future__ import annotations

import fnmatch
import importlib.metadata
import importlib.util
import json
import pickle
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml
from torch import nn

from rlhp.agents.factory import ALGORITHMS, hyperparameters
from rlhp.envs import zoo
from rlhp.envs.presets import PRESETS, get_preset
from rlhp.envs.zoo import (
    LinearSchedule,
    ZooError,
    entry_from_mapping,
    parse_python_value,
    zoo_values,
)

ROOT = Path(__file__).resolve().parents[1]


def test_mujoco_presets_normalise_per_algorithm_as_the_zoo_does():
    preset = PRESETS["HalfCheetah-v5"]
    assert preset.normalize_for("ppo") is True
    assert preset.normalize_for("a2c") is True and preset.normalize_for("trpo") is True
    assert preset.normalize_for("sac") is False


def test_classic_control_presets_keep_their_normalisation_for_every_algorithm():
    for env_id, expected in [("CartPole-v1", False), ("Pendulum-v1", False),
                             ("MountainCarContinuous-v0", True)]:  # fmt: skip
        preset = PRESETS[env_id]
        assert preset.normalize == expected
        assert {preset.normalize_for(a) for a in ALGORITHMS} == {expected}


def test_an_env_without_a_preset_takes_the_zoos_values_for_each_algorithm_it_lists():
    preset = get_preset("Acrobot-v1")
    # zoo_data/ppo.yml (rl_zoo3's hyperparams/ppo.yml), "Acrobot-v1".
    assert preset.algo_kwargs["ppo"] == {
        "n_steps": 256, "gae_lambda": 0.94, "gamma": 0.99, "n_epochs": 4, "ent_coef": 0.0,
    }  # fmt: skip
    assert preset.algo_n_envs["ppo"] == 16 and preset.normalize_for("ppo") is True
    # trpo.yml: 2 envs, n_steps 1024; a2c.yml: 16 envs; sac.yml does not list Acrobot.
    assert preset.algo_n_envs["trpo"] == 2 and preset.algo_kwargs["trpo"] == {"n_steps": 1024}
    assert preset.algo_n_envs["a2c"] == 16
    assert "sac" not in preset.algo_kwargs and "sac" not in preset.algo_n_envs
    pickle.loads(pickle.dumps(preset))  # goes to the worker processes as it is


def test_the_zoos_n_envs_reaches_the_run(tmp_path):
    from rlhp.config import TrainConfig
    from rlhp.loop.plan import plan_run

    cfg = TrainConfig(env_id="Acrobot-v1", steps=1000, reward="true", sync=True,
                      run_dir=str(tmp_path / "run"), progress=False)  # fmt: skip
    assert plan_run(cfg, resume=False).preset.n_envs == 16


def test_another_version_of_a_listed_task_takes_its_entry():
    entry = zoo_values("ppo", "Humanoid-v5")  # the zoo lists Humanoid-v4
    assert entry is not None and entry.zoo_env_id == "Humanoid-v4"
    assert entry.normalize and entry.algo_kwargs["gamma"] == 0.95
    assert entry.algo_kwargs["policy_kwargs"]["activation_fn"] is nn.ReLU
    assert "n_timesteps" in entry.dropped and "policy" in entry.dropped
    assert zoo_values("ppo", "NoSuchTask-v0") is None
    assert zoo_values("ppo", "default") is None


def _policy_kwargs_strings(algo: str) -> list[tuple[str, str]]:
    table = yaml.safe_load((zoo.hyperparams_dir() / f"{algo}.yml").read_text())
    return [(env, e["policy_kwargs"]) for env, e in table.items() if "policy_kwargs" in e]


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_policy_kwargs_string_of_the_zoo_parses(algo):
    strings = _policy_kwargs_strings(algo)
    assert strings
    for env, text in strings:
        value = parse_python_value(text)
        assert isinstance(value, dict) and value, (env, text)
        if env != "atari":  # parsed, but not used: rlhp does not apply the zoo's Atari wrappers
            entry = zoo_values(algo, env)
            assert entry is not None and entry.algo_kwargs["policy_kwargs"] == value


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_entry_of_the_zoo_reads(algo):
    for env in yaml.safe_load((zoo.hyperparams_dir() / f"{algo}.yml").read_text()):
        if env not in ("default", "atari"):
            entry = zoo_values(algo, env)
            assert entry is not None and not set(entry.algo_kwargs) & set(zoo.DROPPED_KEYS)


# Run in a child process in which rl_zoo3 cannot be imported, nor even found: a plain
# ``pip install rlhp``. It prints what rlhp gives Acrobot-v1 for each algorithm.
_WITHOUT_RL_ZOO3 = """
import importlib.abc, importlib.util, json, sys

class BlockRlZoo3(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "rl_zoo3" or name.startswith("rl_zoo3."):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None

sys.meta_path.insert(0, BlockRlZoo3())
try:
    import rl_zoo3  # noqa: F401
except ImportError:
    pass
else:
    raise SystemExit("rl_zoo3 is still importable")

from rlhp.agents.factory import ALGORITHMS, hyperparameters
from rlhp.envs import zoo
from rlhp.envs.presets import get_preset

preset = get_preset("Acrobot-v1")
out = {
    "dir": str(zoo.hyperparams_dir()),
    "algos": {
        algo: {
            "kwargs": hyperparameters(algo, preset),
            "n_envs": preset.algo_n_envs.get(algo),
            "normalize": preset.normalize_for(algo),
        }
        for algo in ALGORITHMS
        if algo in preset.algo_kwargs
    },
    "rl_zoo3_loaded": any(m.split(".")[0] == "rl_zoo3" for m in sys.modules),
}
print(json.dumps(out))
"""


def test_without_rl_zoo3_acrobot_gets_the_values_of_the_vendored_files():
    run = subprocess.run([sys.executable, "-c", _WITHOUT_RL_ZOO3], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["rl_zoo3_loaded"] is False
    assert Path(got["dir"]) == Path(zoo.__file__).resolve().with_name("zoo_data")
    # What the zoo's files say, read here directly: every key but the run's length and policy,
    # with n_envs and normalize as rlhp's own fields.
    expected = {}
    for algo in ALGORITHMS:
        table = yaml.safe_load((zoo.hyperparams_dir() / f"{algo}.yml").read_text())
        if "Acrobot-v1" in table:
            entry = dict(table["Acrobot-v1"])
            n_envs, normalize = entry.pop("n_envs", 1), entry.pop("normalize", False)
            entry.pop("n_timesteps"), entry.pop("policy")
            expected[algo] = {"kwargs": entry, "n_envs": n_envs, "normalize": normalize}
    assert set(expected) == {"ppo", "a2c", "trpo"}  # sac.yml does not list Acrobot
    assert got["algos"] == expected
    assert got["algos"]["ppo"]["kwargs"] == {
        "n_steps": 256, "gae_lambda": 0.94, "gamma": 0.99, "n_epochs": 4, "ent_coef": 0.0,
    }  # fmt: skip


def test_the_vendored_files_are_one_per_algorithm_with_the_zoos_licence_and_source():
    folder = zoo.hyperparams_dir()
    assert folder.parent == Path(zoo.__file__).resolve().parent
    assert sorted(p.stem for p in folder.glob("*.yml")) == sorted(ALGORITHMS)
    assert sorted(zoo.ZOO_ALGORITHMS) == sorted(ALGORITHMS)
    licence = (folder / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "Copyright (c) 2019 Antonin RAFFIN" in licence
    note = (folder / "README.md").read_text()
    assert f"`rl_zoo3` package,\nversion **{zoo.ZOO_VERSION}**" in note
    assert "github.com/DLR-RM/rl-baselines3-zoo" in note


def test_a_non_editable_install_ships_the_vendored_files():
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    globs = package_data["package-data"]["rlhp"]
    package = ROOT / "src" / "rlhp"
    files = [p.relative_to(package).as_posix() for p in zoo.hyperparams_dir().iterdir()]
    assert {"LICENSE", "README.md"} <= {Path(f).name for f in files}
    for name in files:
        assert any(fnmatch.fnmatchcase(name, g) for g in globs), name


def test_vendored_files_are_identical_to_the_installed_rl_zoo3s():
    # Found, not imported: rl_zoo3's modules need its own dependencies and patch Gymnasium.
    spec = importlib.util.find_spec("rl_zoo3")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("rl_zoo3 is not installed")
    version = importlib.metadata.version("rl_zoo3")
    if version != zoo.ZOO_VERSION:
        pytest.skip(f"rl_zoo3 {version} is installed; the files are rl_zoo3 {zoo.ZOO_VERSION}'s")
    installed = Path(next(iter(spec.submodule_search_locations))) / "hyperparams"
    for algo in ALGORITHMS:
        vendored = (zoo.hyperparams_dir() / f"{algo}.yml").read_bytes()
        assert vendored == (installed / f"{algo}.yml").read_bytes(), algo


def test_a_missing_vendored_file_is_an_error_not_sb3s_defaults(monkeypatch, tmp_path):
    monkeypatch.setattr(zoo, "hyperparams_dir", lambda: tmp_path)
    zoo._load.cache_clear()
    try:
        with pytest.raises(ZooError, match="ppo.yml is missing"):
            zoo_values("ppo", "Acrobot-v1")
    finally:
        monkeypatch.undo()
        zoo._load.cache_clear()
    assert zoo_values("ppo", "Acrobot-v1") is not None


def test_the_parser_reads_the_zoos_expressions_without_executing_them():
    text = ("dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, "
            "net_arch=dict(pi=[256, 256], vf=[256, 256]))")  # fmt: skip
    assert parse_python_value(text) == {
        "log_std_init": -2, "ortho_init": False, "activation_fn": nn.ReLU,
        "net_arch": {"pi": [256, 256], "vf": [256, 256]},
    }  # fmt: skip
    assert parse_python_value("{'norm_obs': False, 'norm_reward': True}") == {
        "norm_obs": False, "norm_reward": True,
    }  # fmt: skip
    adam = parse_python_value("dict(optimizer_class=th.optim.Adam, eps=1e-5, t=(1, 'x'))")
    assert adam["optimizer_class"].__name__ == "Adam" and adam["t"] == (1, "x")
    for evil in ["__import__('os').system('true')", "open('/etc/passwd')", "os.system",
                 "nn.ReLU()", "dict(**x)", "1 + 1", "nn.ReLU.__class__", "[x for x in ()]"]:  # fmt: skip
        with pytest.raises(ZooError):
            parse_python_value(evil)


def test_an_entry_becomes_sb3_arguments():
    raw = {
        "normalize": "{'norm_obs': False, 'norm_reward': True}", "n_envs": 8,
        "n_timesteps": 1e6, "policy": "MlpPolicy", "env_wrapper": ["some.Wrapper"],
        "frame_stack": 4, "learning_rate": "lin_7e-4", "clip_range": 0.2,
        "train_freq": [1, "episode"], "ent_coef": "auto",
        "policy_kwargs": "dict(log_std_init=-3.29, ortho_init=False)",
    }  # fmt: skip
    entry = entry_from_mapping("X-v0", raw)
    assert entry.n_envs == 8
    assert entry.normalize is False  # the dict counts as its norm_obs flag
    assert set(entry.dropped) == {"n_timesteps", "policy", "env_wrapper", "frame_stack"}
    assert entry.algo_kwargs == {
        "learning_rate": LinearSchedule(7e-4), "clip_range": 0.2, "train_freq": (1, "episode"),
        "ent_coef": "auto", "policy_kwargs": {"log_std_init": -3.29, "ortho_init": False},
    }  # fmt: skip
    assert entry_from_mapping("X-v0", {"normalize": True}).normalize is True
    with pytest.raises(ZooError, match="unknown schedule"):
        entry_from_mapping("X-v0", {"learning_rate": "exp_1e-3"})


def test_a_linear_schedule_follows_sb3s_progress_remaining():
    schedule = LinearSchedule(7e-4)
    assert schedule(1.0) == pytest.approx(7e-4)  # start of training
    assert schedule(0.5) == pytest.approx(3.5e-4)
    assert schedule(0.0) == 0.0  # end
    assert pickle.loads(pickle.dumps(schedule)) == schedule


def test_zoo_values_reach_the_agent():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.agents.factory import make_agent

    raw = {
        "learning_rate": "lin_7e-4",
        "n_steps": 8,
        "policy_kwargs": "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh)",
    }
    values = entry_from_mapping("Pendulum-v1", raw).algo_kwargs
    preset = PRESETS["Pendulum-v1"].with_overrides(algo_kwargs={"a2c": values})
    kwargs = hyperparameters("a2c", preset)
    assert kwargs["policy_kwargs"]["activation_fn"] is nn.Tanh
    venv = DummyVecEnv([preset.make_env])
    try:
        agent = make_agent("a2c", venv, preset, seed=0)
        assert agent.n_steps == 8
        assert agent.lr_schedule(1.0) == pytest.approx(7e-4)
        assert agent.lr_schedule(0.0) == 0.0
        assert agent.policy.log_std.detach().mean().item() == pytest.approx(-2.0)
    finally:
        venv.close()


def test_naming_the_algorithms_imports_no_learning_library():
    import subprocess
    import sys

    code = ("import sys, rlhp.agents.factory as a; assert a.ALGORITHMS == ('ppo', 'a2c', 'trpo', 'sac'); "
            "print(sorted(m for m in ('torch', 'stable_baselines3', 'sb3_contrib') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_hopper_trains_with_trpo_unless_a_method_or_option_says_otherwise(tmp_path):
    from rlhp.config import TrainConfig
    from rlhp.loop.plan import plan_run

    assert TrainConfig.for_env("Hopper-v5").algo == "trpo"  # the preset's choice
    assert TrainConfig.for_env("HalfCheetah-v5").algo == "ppo"
    assert TrainConfig.for_env("Hopper-v5", algo="ppo").algo == "ppo"  # the option wins
    assert TrainConfig.for_env("Hopper-v5", method="pebble").algo == "sac"  # so does a method
    # The run gets the zoo's TRPO values for Hopper, with its 2 envs.
    cfg = TrainConfig.for_env("Hopper-v5", steps=1000, sync=True, run_dir=str(tmp_path / "r"))
    preset = plan_run(cfg, resume=False).preset
    assert preset.n_envs == 2 and preset.algo_kwargs["trpo"]["n_critic_updates"] == 20
