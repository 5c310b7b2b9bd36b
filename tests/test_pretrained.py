"""The shipped models (sb3_mapf.models): load by name with no unpickling, act, refuse edited copies."""

from __future__ import annotations

import fnmatch
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from sb3_mapf import MADDPG, load, models, predict_actions
from sb3_mapf.cli import main
from sb3_mapf.config import load_config
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.layout import OBS_LAYOUT
from sb3_mapf.maddpg.model_file import ModelFileError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shipped():
    return load("pretrained:movingai")


def _load_without_unpickling(monkeypatch, load):
    """``load()`` with unpickling made to fail (SB3 unpickles data entries with cloudpickle)."""
    import pickle

    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("the shipped model was unpickled")

    with monkeypatch.context() as patch:
        patch.setattr(cloudpickle, "loads", refuse)
        patch.setattr(pickle, "loads", refuse)
        patch.setattr(pickle, "load", refuse)
        return load()


def _env(n_agents: int, seed: int):
    config = load_config(models.config_path("movingai"))
    env = mapf_v0.parallel_env(**config.env.env_kwargs(n_agents=n_agents, map_name="random-32-32-10"))
    obs, _ = env.reset(seed=seed)
    return env, obs


def test_registry_entries_are_complete_and_shipped():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for name in models.names():
        entry = models.get(name)
        assert re.fullmatch(r"[0-9a-f]{64}", entry.sha256)
        assert entry.file_path.is_file() and entry.config_path.is_file()
        # a non-editable install carries both files (package data of sb3_mapf)
        for rel in (entry.file_path, entry.config_path):
            inside = rel.relative_to(ROOT / "sb3_mapf").as_posix()
            assert any(fnmatch.fnmatch(inside, p) for p in patterns["sb3_mapf"]), inside
        # small enough for the wheel: an inference copy (movingai-pibt's 1.07 MB is mostly its
        # untrained central critic for 8 robots, whose first layer alone holds 2952 x 64 weights)
        assert entry.file_path.stat().st_size < 1_500_000
        assert models.sha256_of(entry.file_path) == entry.sha256


def test_loads_by_name_without_unpickling_and_acts_for_any_team_size(monkeypatch):
    model = _load_without_unpickling(monkeypatch, lambda: load("pretrained:movingai"))
    by_path = _load_without_unpickling(monkeypatch, lambda: MADDPG.load(models.path("movingai")))
    assert type(model) is MADDPG
    for n_agents, seed in ((8, 3), (12, 4)):
        env, obs = _env(n_agents, seed)
        actions = predict_actions(model, obs)
        assert set(actions) == set(env.agents)
        assert all(env.action_space(a).contains(act) for a, act in actions.items())
        assert predict_actions(model, obs) == actions  # deterministic
        # the same observations give the same actions whatever the file is loaded through
        assert predict_actions(by_path, obs) == actions


def test_a_model_loaded_to_act_has_a_one_slot_buffer_and_the_same_actions():
    full = load("pretrained:movingai")
    acting = load("pretrained:movingai", acting_only=True)
    assert full.buffer_size > 1 and acting.buffer_size == 1 and acting.replay_buffer.buffer_size == 1
    env, obs = _env(12, 5)
    assert predict_actions(acting, obs) == predict_actions(full, obs)
    # a custom_objects of the caller's own still reaches SB3 beside it
    tuned = load("pretrained:movingai", acting_only=True, custom_objects={"learning_starts": 7})
    assert (tuned.buffer_size, tuned.learning_starts) == (1, 7)


def test_it_acts_like_its_guide(shipped):
    # trained to reproduce the yield guide: its move is the observation's guide one-hot nearly always
    agree = total = 0
    for seed in range(3):
        env, obs = _env(16, 100 + seed)
        for _ in range(20):
            actions = predict_actions(shipped, obs)
            agree += sum(int(np.argmax(obs[a][OBS_LAYOUT.expert])) == actions[a] for a in obs)
            total += len(obs)
            obs, *_ = env.step(actions)
            if not obs:
                break
    assert agree / total > 0.99  # measured: every one of 50 008 decisions at K = 8, 16, 32


def test_an_edited_copy_fails_its_sha256_check(tmp_path, monkeypatch):
    copy = tmp_path / "models"
    shutil.copytree(models.HERE, copy, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    monkeypatch.setattr(models, "HERE", copy)
    assert models.path("movingai") == copy / "movingai.zip"  # the intact copy passes
    raw = bytearray((copy / "movingai.zip").read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (copy / "movingai.zip").write_bytes(bytes(raw))
    message = r"movingai\.zip: shipped model pretrained:movingai fails its SHA-256 check \(expected "
    with pytest.raises(ModelFileError, match=message):
        load("pretrained:movingai")
    with pytest.raises(ModelFileError, match="SHA-256"):
        models.path("movingai")


def test_unknown_name_lists_the_available_ones(capsys):
    with pytest.raises(models.UnknownModelError, match=r"'nope'; available: pretrained:movingai"):
        load("pretrained:nope")
    with pytest.raises(models.UnknownModelError, match="available: pretrained:movingai"):
        load("pretrained:")
    assert main(["evaluate", "pretrained:nope", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "no shipped model named 'nope'" in err and "pretrained:movingai" in err


def test_cli_evaluates_the_shipped_model(tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["--maps", "random-32-32-10", "--agents", "8", "--episodes", "2", "--out", str(out)]
    assert main(["evaluate", "pretrained:movingai", *args]) == 0
    assert "pretrained:movingai" in capsys.readouterr().out
    data = json.loads((out / "eval.json").read_text())
    assert [(m["map_name"], m["n_agents"]) for m in data["metrics"]] == [("random-32-32-10", 8)]
    assert len(data["episodes"]) == 2
    png = tmp_path / "episode.png"
    assert main(["render", "pretrained:movingai", "--map", "env3", "--agents", "4", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_training_config_never_saw_the_evaluation_maps():
    trained = load_config(models.config_path("movingai"))
    benchmark = load_config(ROOT / "configs" / "movingai.yaml")
    assert trained.env.guide == "yield" and trained.algo.policy == "KNearestPolicy"
    stages = [s.map_name for s in trained.curriculum.stages] + [trained.env.map_name]
    assert all(re.fullmatch(r"[a-z]+-\d+-\d+-\d+-s[1-9]\d*", name) for name in stages), stages
    assert not set(stages) & set(benchmark.eval.maps)
    # the shipped config is the one in configs/ that the registry's command names, as the run resolved
    # it; what does not shape training (evaluation, picture, the benchmark's method list) may differ
    source = load_config(ROOT / "configs" / "movingai-train.yaml")
    after_training = {"eval", "render", "benchmark"}
    assert source.model_dump(exclude=after_training) == trained.model_dump(exclude=after_training)


def test_docs_quote_the_registry():
    page = (ROOT / "docs" / "PRETRAINED.md").read_text()
    for name in models.names():
        entry = models.get(name)
        assert entry.sha256 in page and entry.command in page.replace("\\\n", "")


def test_ship_writes_a_smaller_copy_that_acts_the_same(tmp_path):
    from sb3_mapf import make_vec_env
    from sb3_mapf.models.shipping import ship

    config = load_config(models.config_path("movingai"))
    venv = make_vec_env("mapf_v0", n_envs=2, **config.env.env_kwargs(n_agents=4, map_name="random-32-32-10"))
    model = MADDPG("KNearestPolicy", venv, policy_kwargs={"net_arch": {"pi": [32], "qf": [32]}}, seed=1)
    model._last_obs = venv.reset()  # the rollout leftovers a trained model holds
    run = tmp_path / "run"
    run.mkdir()
    model.save(run / "model.zip")
    shutil.copyfile(models.config_path("movingai"), run / "config.yaml")
    out = ship(run, "movingai", out_dir=tmp_path / "shipped")
    assert out["bytes"] < (run / "model.zip").stat().st_size
    assert out["sha256"] == models.sha256_of(out["file"])
    copy = load(out["file"])
    obs = venv.reset()
    np.testing.assert_array_equal(copy.predict(obs, deterministic=True)[0], model.predict(obs, True)[0])
    for online, target in ((copy.actor, copy.actor_target), (copy.critic, copy.critic_target)):
        for p, t in zip(online.parameters(), target.parameters(), strict=True):
            assert t.data_ptr() != p.data_ptr()  # loaded as separate tensors: training it further works
            assert bool((t == p).all())
    assert all(not opt.state for opt in (copy.actor.optimizer, copy.critic.optimizer))


def test_the_models_command(tmp_path, capsys):
    from sb3_mapf.models.__main__ import main as models_main

    assert models_main(["list"]) == 0
    listed = capsys.readouterr().out
    assert "pretrained:movingai" in listed and models.get("movingai").command in listed
    assert models_main(["check"]) == 0
    assert "pretrained:movingai" in capsys.readouterr().out
    assert models_main(["ship", str(tmp_path), "movingai", "--out-dir", str(tmp_path / "o")]) == 2
    assert f"{tmp_path / 'model.zip'} does not exist" in capsys.readouterr().err
    assert models_main(["ship", str(tmp_path), "nope"]) == 2
    assert "available: pretrained:movingai" in capsys.readouterr().err
