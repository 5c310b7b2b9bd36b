"""Trained models in the benchmark: ``benchmark.methods`` takes ``pretrained:NAME`` or a model file, which is
evaluated as it is, with the same episodes and evaluation code as the other methods, and shown on the field
page as a learned method."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sb3_mapf import load, methods, models
from sb3_mapf.benchmark.field_page import FIELD_METRICS, field_page
from sb3_mapf.benchmark.runner import check_method_fits, method_dir, run_benchmark, train_method
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.evaluation.evaluation import evaluate
from sb3_mapf.methods import get_method
from sb3_mapf.training.train import eval_env_kwargs, evaluate_with_config, method_env, method_env_kwargs

ROOT = Path(__file__).resolve().parents[1]
MOVINGAI = ROOT / "configs" / "movingai.yaml"
SHIPPED = "pretrained:movingai"


@pytest.fixture
def model_dir(tmp_path):
    """A run directory holding a copy of the shipped model (a model given by path, not by name)."""
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(models.path("movingai"), run / "model.zip")
    return run


def _tiny(extra: list[str] = ()) -> object:
    # teams of 3 and 5: the model was trained with 8 robots, its shared actor acts for any K
    return load_config(
        MOVINGAI,
        [
            f'benchmark.methods=[yield, "{SHIPPED}"]',
            "eval.maps=[random-32-32-10]",
            "eval.agents=[3, 5]",
            "eval.episodes=2",
            "env.max_steps=40",
            *extra,
        ],
    )


def test_config_takes_shipped_models_and_model_files(model_dir):
    # the recipe shows both learned models, and the greedy ranking the shielded one must beat
    assert load_config(MOVINGAI).benchmark.methods[-3:] == ["cs-pibt", SHIPPED, "pretrained:movingai-pibt"]
    zip_file = str(model_dir / "model.zip")
    cfg = load_config(None, [f'benchmark.methods=[yield, "{SHIPPED}", "{zip_file}", "{model_dir}"]'])
    assert cfg.benchmark.methods == ["yield", SHIPPED, zip_file, str(model_dir)]
    entry = get_method(SHIPPED)
    assert (entry.label, entry.kind, entry.deterministic, entry.needs_training) == (
        "learned (pretrained:movingai)",
        "model",
        True,
        False,
    )
    assert get_method(zip_file).label == f"learned ({zip_file})"


def test_bad_model_entries_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_config(None, ['benchmark.methods=[yield, "pretrained:nope"]'])
    assert (
        "benchmark.methods.1 = 'pretrained:nope': Value error, no shipped model named 'nope'; "
        "available: pretrained:movingai" in str(err.value)
    )
    missing = str(tmp_path / "gone" / "model.zip")
    with pytest.raises(ConfigError) as err:
        load_config(None, [f'benchmark.methods=["{missing}"]'])
    assert f"benchmark.methods.0 = '{missing}': Value error, model file '{missing}' not found" in str(
        err.value
    )
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    with pytest.raises(ValueError, match="not found; give a model .zip, a run directory with a model.zip"):
        get_method(str(empty_dir))
    with pytest.raises(ConfigError) as err:
        load_config(None, ["benchmark.methods=[sac]"])
    message = str(err.value)
    assert "benchmark.methods.0 = 'sac': Input should be 'astar', 'yield'" in message
    assert (
        "or a trained model: pretrained:NAME (a shipped model) or a model file (.zip) / run directory"
        in message
    )
    with pytest.raises(ValueError, match="unknown method 'sac'; allowed: astar, .*, or a trained model"):
        get_method("sac")
    # a trained model takes no constructor arguments: method_kwargs is for what the benchmark trains
    with pytest.raises(ConfigError, match="method_kwargs"):
        load_config(None, [f'benchmark.method_kwargs={{"{SHIPPED}": {{x: 1}}}}'])


def test_a_model_acts_with_the_observation_and_shield_it_was_trained_with(model_dir):
    # the shipped models' configs say what they see and which shield their actions go through
    config = _tiny(["env.guide=astar", "env.obs_extras=[cost_to_go]"])
    assert method_env(SHIPPED) == {"guide": "yield", "obs_extras": (), "shield": None}
    assert method_env_kwargs(config, SHIPPED)["guide"] == "yield"
    assert method_env_kwargs(config, SHIPPED)["obs_extras"] == ()
    shielded = method_env_kwargs(config, "pretrained:movingai-pibt")
    assert (shielded["guide"], shielded["obs_extras"], shielded["shield"]) == (
        "astar",
        ("cost_to_go",),
        "pibt",
    )
    # a policy that fixes nothing gets the config's env; cs-pibt only its shield
    assert method_env_kwargs(config, "yield") == eval_env_kwargs(config)
    assert method_env_kwargs(config, "cs-pibt") == {**eval_env_kwargs(config), "shield": "pibt"}
    check_method_fits(config, SHIPPED)  # its own guide and channels: it fits whatever the config's are
    # a model file without its training config: only its observation shape can say what it needs
    assert method_env(str(model_dir)) == {}
    with pytest.raises(
        ValueError, match=r"expects observations of shape \(279,\), the benchmark's env gives"
    ):
        check_method_fits(config, str(model_dir))
    check_method_fits(_tiny(), "yield")  # a policy that fixes nothing has nothing to check


def test_a_method_the_env_refuses_fails_before_any_run(tmp_path):
    config = _tiny(["env.physics=mpe", "benchmark.methods=[yield, cs-pibt]"])
    with pytest.raises(
        ValueError, match=r"cs-pibt acts with env.shield = 'pibt', which this env refuses: .*mpe"
    ):
        run_benchmark(config, tmp_path / "a")
    assert not (tmp_path / "a" / "yield").exists()  # nothing was evaluated
    with pytest.raises(ValueError, match=r"env settings \['map_name'\] are not ones a method may fix"):
        methods.Method("x", "scripted", factory="m:f", env={"map_name": "env1"})


def test_cs_pibt_is_the_astar_expert_behind_the_pibt_shield():
    # the same episodes played by the astar policy with shield="pibt" give cs-pibt's records exactly
    config = _tiny(["eval.agents=[5]"])
    kwargs = {**eval_env_kwargs(config), "shield": "pibt"}
    direct = evaluate(get_method("astar").make_policy(0), maps=config.eval.maps, n_agents=[5], episodes=2,
                      seed=config.eval.seed, scenarios=config.eval.scenarios, **kwargs)  # fmt: skip
    ours = evaluate_with_config(get_method("cs-pibt").make_policy(0), config, "cs-pibt")
    assert [r.to_dict() for r in ours.episodes] == [r.to_dict() for r in direct.episodes]
    assert all((r.collisions == 0).all() for r in ours.episodes)  # the shield's guarantee
    plain = evaluate_with_config(get_method("astar").make_policy(0), config, "astar")
    assert [r.to_dict() for r in plain.episodes] != [r.to_dict() for r in ours.episodes]


def test_the_benchmark_evaluates_the_model_like_the_others(tmp_path, monkeypatch):
    config = _tiny()
    model = load(SHIPPED)
    # the same evaluation code and episodes, called directly, give the benchmark's records exactly
    direct = evaluate(
        model,
        maps=config.eval.maps,
        n_agents=config.eval.agents,
        episodes=2,
        seed=config.eval.seed,
        scenarios=config.eval.scenarios,
        **method_env_kwargs(config, SHIPPED),  # its own guide: the benchmark's env names none
    )
    # decentralized: every step is one forward of the shared actor, one row per robot
    batches: list[int] = []
    cls = type(model)
    predict = cls.predict

    def counting(self, obs, *args, **kwargs):
        batches.append(len(obs))
        return predict(self, obs, *args, **kwargs)

    monkeypatch.setattr(cls, "predict", counting)
    report = run_benchmark(config, tmp_path / "bench")
    assert list(report.results) == ["yield", SHIPPED]
    assert list(report.results[SHIPPED]) == [0]  # deterministic: evaluated once
    result = report.results[SHIPPED][0]
    assert [r.to_dict() for r in result.episodes] == [r.to_dict() for r in direct.episodes]
    steps = {3: sum(r.steps for r in result.episodes if len(r.on_target) == 3)}
    steps[5] = sum(r.steps for r in result.episodes if len(r.on_target) == 5)
    assert sorted(set(batches)) == [3, 5]
    assert batches.count(3) == steps[3] and batches.count(5) == steps[5]
    for n in (3, 5):
        agg = result.get("random-32-32-10", n).aggregates
        assert 0.0 <= agg["success_rate"] <= 1.0 and 0.0 <= agg["on_target_share"] <= 1.0
        # the step limit caps every agent's time: the costs are finite, above 0 and at most the limit's
        worst = max(r.time_limit / min(r.lower_bound) for r in result.episodes if len(r.on_target) == n)
        assert 0.0 < agg["ratio_to_lower_bound"] <= worst
    assert (tmp_path / "bench" / method_dir(SHIPPED) / "seed0" / "eval.json").is_file()
    assert method_dir(SHIPPED) == "pretrained-movingai"
    # the page: a row in every table, a line of the run's facts, and the plot
    page = report.markdown
    assert page.count("| learned (pretrained:movingai) |") == len(FIELD_METRICS)
    assert "- learned (pretrained:movingai): a trained model loaded, not trained here" in page
    assert (tmp_path / "bench" / "movingai-success-vs-agents.png").stat().st_size > 10_000
    success = result.get("random-32-32-10", 3).aggregates["success_rate"]
    row = next(line for line in page.splitlines() if line.startswith("| learned (pretrained:movingai) |"))
    assert row.split(" | ")[1] == f"{100 * success:.1f} %"
    # train_method hands back the loaded model, not a training run
    loaded = train_method(config, SHIPPED, 0, tmp_path / "x")
    assert type(loaded) is cls and not (tmp_path / "x").exists()


def test_the_plot_draws_the_learned_line(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes

    from sb3_mapf.benchmark import field_page as page_module

    config = _tiny(["eval.episodes=1", "eval.agents=[3]",
                    f'benchmark.methods=[yield, "{SHIPPED}", "pretrained:movingai-pibt"]'])  # fmt: skip
    report = run_benchmark(config, tmp_path / "bench")
    drawn: list[dict] = []
    plot = Axes.plot

    def record(self, *args, **kwargs):
        drawn.append({"y": list(args[1]), **kwargs})
        return plot(self, *args, **kwargs)

    monkeypatch.setattr(Axes, "plot", record)
    page_module.plot_success_against_agents(config, report, tmp_path / "p.png")
    learned = [d for d in drawn if d["label"] == "learned (pretrained:movingai)"]
    assert len(learned) == 1 and learned[0]["color"] == "black" and learned[0]["marker"] == "*"
    # a second model is a line of its own, not drawn over the first's
    shielded = [d for d in drawn if d["label"] == "learned (pretrained:movingai-pibt)"]
    assert len(shielded) == 1
    assert (shielded[0]["marker"], shielded[0]["linestyle"]) != (
        learned[0]["marker"],
        learned[0]["linestyle"],
    )
    expected = 100 * report.results[SHIPPED][0].get("random-32-32-10", 3).aggregates["success_rate"]
    assert np.isclose(learned[0]["y"][0], expected)
    assert "## random-32-32-10" in field_page(config, report)
    assert methods.MODEL_LABEL.format(SHIPPED) in field_page(config, report)


def test_evaluate_runs_cs_pibt_by_name_behind_its_shield(tmp_path, capsys):
    from sb3_mapf.cli import main

    out = tmp_path / "eval"
    args = ["--maps", "random-32-32-10", "--agents", "8", "--episodes", "1", "--out", str(out)]
    assert main(["evaluate", "cs-pibt", *args]) == 0
    data = json.loads((out / "eval.json").read_text())
    assert data["episodes"][0]["collisions"] == [0] * 8  # the shield's guarantee, by name alone


def test_a_set_of_the_shield_on_the_command_line_wins_over_the_model_s_own(tmp_path):
    from sb3_mapf.cli import main

    args = ["--maps", "random-32-32-10", "--agents", "6", "--episodes", "1"]
    assert main(["evaluate", SHIPPED, *args, "--out", str(tmp_path / "own")]) == 0
    assert main(["evaluate", SHIPPED, *args, "--set", "env.shield=pibt", "--out", str(tmp_path / "set")]) == 0
    own, shielded = (
        json.loads((tmp_path / d / "eval.json").read_text())["episodes"][0] for d in ("own", "set")
    )
    assert own["messages"] == [] and len(shielded["messages"]) == 6  # its own: no shield; asked: the shield
    assert shielded["collisions"] == [0] * 6
