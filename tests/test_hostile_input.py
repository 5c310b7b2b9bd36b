"""What a hostile or careless user meets: clear errors and nothing lost (each reproduced first)."""

from __future__ import annotations

import pytest
from stable_baselines3.common.callbacks import BaseCallback

from sb3_mapf.cli import main
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.training.checkpoints import latest_checkpoint
from sb3_mapf.training.train import train

TINY = [
    "env.n_agents=2",
    "env.max_steps=12",
    "train.total_timesteps=400",
    "train.n_envs=1",
    "train.loggers=[csv]",
    "train.verbose=0",
    "algo.learning_starts=40",
    "algo.batch_size=16",
    "algo.actor_net=[16]",
    "algo.critic_net=[16]",
    "eval.episodes=2",
    "eval.maps=[env1]",
    "eval.agents=[2]",
    "render.enabled=false",
]


def test_a_binary_config_file_is_a_config_error(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_bytes(b"\x00\xff\xfebinary")
    with pytest.raises(ConfigError, match="not a text file"):
        load_config(path)
    (tmp_path / "bom.yaml").write_bytes(b"\xef\xbb\xbfname: bom\n")  # a BOM is text
    assert load_config(tmp_path / "bom.yaml").name == "bom"


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", " x", "a\\b"])
def test_a_run_name_cannot_leave_runs(name):
    with pytest.raises(ConfigError, match="plain directory name"):
        load_config(None, [f"name={name!r}"])


def test_evaluate_errors_are_one_line(tmp_path, capsys):
    assert main(["evaluate", "astar", "--maps", "nope", "--episodes", "1"]) == 2
    assert "unknown map 'nope'" in capsys.readouterr().err
    assert main(["evaluate", "astar", "--maps", "env1", "--agents", "100000", "--episodes", "1"]) == 2
    assert "at most 256 agents" in capsys.readouterr().err
    file = tmp_path / "afile"
    file.write_text("keep me")
    assert main(["evaluate", "astar", "--maps", "env1", "--episodes", "1", "--out", str(file)]) == 2
    assert "is a file" in capsys.readouterr().err and file.read_text() == "keep me"


class _Boom(BaseCallback):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise RuntimeError("boom")
        return True


def test_a_crash_keeps_a_checkpoint_to_resume_from(tmp_path):
    config = load_config(None, TINY)
    with pytest.raises(RuntimeError, match="boom"):
        train(config, tmp_path / "run", callbacks=[_Boom(at=200)])
    last = latest_checkpoint(tmp_path / "run" / "checkpoints")
    assert last is not None and last.num_timesteps >= 200
    model = train(config, tmp_path / "run", resume=True)
    assert model.num_timesteps == 400


def test_evaluate_of_a_run_dir_keeps_the_training_evaluation(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--run-dir", str(run), *[f"--set={s}" for s in TINY]]) == 0
    before = (run / "eval.json").read_bytes()
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    assert (run / "eval.json").read_bytes() == before  # the training's own 2-episode evaluation
    assert (run / "eval_2.json").is_file() and "eval_2.json" in capsys.readouterr().out


def test_evaluate_writes_eval_tables_beside_a_file_that_is_not_one(tmp_path):
    """Only the tables decide the name: a user's own ``eval.log`` in the folder does not make it eval_2."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "eval.log").write_text("my notes\n")
    args = ["evaluate", "yield", "--maps", "env1", "--agents", "2", "--episodes", "1", "--out", str(out)]
    assert main(args) == 0
    assert (out / "eval.json").is_file() and not (out / "eval_2.json").exists()
    assert (out / "eval.log").read_text() == "my notes\n"
    assert main(args) == 0  # the tables exist now: a second evaluation keeps them
    assert (out / "eval_2.json").is_file()
