"""Same config and seed on CPU: identical parameters and evaluation metrics; another seed: a different run."""

from __future__ import annotations

import os

import pytest
import torch as th

from sb3_mapf.config import load_config
from sb3_mapf.evaluation.evaluation import evaluate
from sb3_mapf.training.train import train

th.set_num_threads(1)  # same thread count for both runs (and 2 shared cores)

QUICKSTART = os.path.join(os.path.dirname(__file__), "..", "configs", "quickstart.yaml")
SETTINGS = [
    "train.total_timesteps=600",
    "algo.learning_starts=160",
    "algo.batch_size=32",
    "algo.buffer_size=2000",
    "env.max_steps=30",
    "train.n_envs=2",
    "train.checkpoint_freq=0",
    "train.progress_bar=false",
    "train.verbose=0",
    "train.loggers=[csv]",
    "algo.device=cpu",
    "curriculum.stages.0.episodes=4",
]


def _run(tmp_path, name: str, seed: int):
    config = load_config(QUICKSTART, [*SETTINGS, f"train.seed={seed}"])
    model = train(config, tmp_path / name)
    result = evaluate(model, maps=["env1", "env2"], n_agents=[2], episodes=3, seed=7, deterministic=True)
    params = {k: v.clone() for k, v in model.policy.state_dict().items()}
    return params, result


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_run(tmp_path):
    params_a, eval_a = _run(tmp_path, "a", seed=3)
    params_b, eval_b = _run(tmp_path, "b", seed=3)
    params_c, eval_c = _run(tmp_path, "c", seed=4)
    assert params_a.keys() == params_b.keys()
    for key in params_a:
        assert th.equal(params_a[key], params_b[key]), key
    assert eval_a.to_markdown() == eval_b.to_markdown()
    assert repr(eval_a.to_dict()) == repr(eval_b.to_dict())  # repr: NaN metrics compare equal too
    assert any(not th.equal(params_a[k], params_c[k]) for k in params_a)
