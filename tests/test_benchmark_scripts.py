"""Smoke runs of the scripts under ``benchmarks/``: each at a tiny size, in its own interpreter, must
exit 0 and print its figures. A broken benchmark (an API that moved, a renamed import) fails here.

``benchmarks/env_throughput.py`` has its own smoke test next to its peers' setup; every other
script must appear in :data:`SMOKED`.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from bench_scripts import BENCHMARKS

from sb3_mapf.cli import main as cli_main

ROOT = BENCHMARKS.parent
NUMBER = r"[-+]?\d+(?:\.\d+)?"

# a training budget of a few hundred agent-steps on small networks, no checkpoints
TINY_TRAINING = [
    "train.total_timesteps=160",
    "train.n_envs=2",
    "train.checkpoint_freq=0",
    "train.progress_bar=false",
    "train.loggers=[csv]",
    "algo.learning_starts=40",
    "algo.batch_size=16",
    "algo.actor_net=[16]",
    "algo.critic_net=[16]",
    "curriculum.enabled=false",
    "env.max_steps=12",
]

SMOKED = {
    "before_after",
    "discrete_relaxation",
    "eval_speed",
    "guide_collisions",
    "imitation_accuracy",
    "learning_table",
    "map_components",
    "physics_cost",
    "shield_cost",
    "shield_preferences",
    "soak",
    "train_throughput",
    "tune_reward_weights",
}
# scripts whose smoke run sits beside the tests of what they measure (named there as "<stem>")
OWN_SMOKE_TEST = {"env_throughput", "planner_speed", "memory", "critic_update_cost", "teacher_cost"}
OWN_SMOKE_TEST |= {"dynamics_cost"}  # tests/test_env_dynamics.py
OWN_SMOKE_TEST |= {"same_episodes"}  # tests/test_same_episodes.py


def run_script(name: str, *args: str, timeout: float = 120) -> str:
    """Run ``benchmarks/<name>.py`` with ``args`` from the repository root; :return: its stdout."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / f"{name}.py"), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, f"{name}.py exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def test_every_benchmark_script_has_a_smoke_test():
    scripts = {path.stem for path in BENCHMARKS.glob("*.py")}
    assert scripts - OWN_SMOKE_TEST == SMOKED, "add a smoke run for every new script under benchmarks/"
    tests = "".join(
        p.read_text() for p in Path(__file__).parent.glob("test_*.py") if p.name != Path(__file__).name
    )
    for stem in scripts & OWN_SMOKE_TEST:  # run by name or by path
        assert f'"{stem}"' in tests or f'"{stem}.py"' in tests, (
            f"benchmarks/{stem}.py has no smoke run in tests/"
        )


def test_physics_cost_smoke():
    """Every physics of the registry is timed, the rigid world first at ratio 1."""
    from sb3_mapf.envs.physics import PHYSICS

    out = run_script("physics_cost", "--quick", "--agents", "4", timeout=300)
    rows = [line.split() for line in out.splitlines() if "agent-steps/s" in line]
    assert [row[0] for row in rows] == list(PHYSICS)
    assert rows[0][-3:] == ["1.00", "x", "rigid"]
    assert all(float(row[1]) > 0 for row in rows)


def test_shield_cost_smoke():
    """Both shields are timed against the env step at each team size, and the episodes report."""
    out = run_script("shield_cost", "--quick", timeout=300)
    costs, episodes = out.split("greedy-preference episodes", 1)
    rows = [line.split() for line in costs.splitlines()[2:]]
    assert [row[0] for row in rows] == ["8", "32"]
    assert all(float(x) > 0 for row in rows for x in row[2:])
    episodes = episodes.splitlines()[2].split()
    assert episodes[:2] == ["8", "random-32-32-10"] and 0.0 <= float(episodes[2]) <= 1.0
    assert float(episodes[3]) == 30.0


def test_shield_preferences_smoke(tmp_path: Path):
    """Greedy preferences and the random walk behind the shield, on the same episodes; the table and the
    permutation test from the files written."""
    out = run_script(
        "shield_preferences", "--methods", "greedy", "random", "--maps", "random-16-16-10-s1",
        "--agents", "4", "--episodes", "3", "--out", str(tmp_path), "--compare", "greedy", "random",
        timeout=300,
    )  # fmt: skip
    greedy = json.loads((tmp_path / "greedy.json").read_text())["cells"][0]
    assert greedy["shield"] == "pibt" and sum(greedy["collisions"]) == 0 and sum(greedy["decisions"]) > 0
    random = json.loads((tmp_path / "random.json").read_text())["cells"][0]
    assert random["shield"] is None and random["decisions"] == [0, 0, 0]
    row = next(
        line for line in out.splitlines() if line.startswith("| greedy | pibt | random-16-16-10-s1 | 4 | 3 |")
    )
    assert row.split("|")[6].strip() == f"{100 * sum(greedy['success']) / 3:.0f} %"
    test_row = next(line for line in out.splitlines() if line.startswith("| random-16-16-10-s1 | 4 |"))
    assert 0.0 <= float(test_row.split("|")[4]) <= 1.0


def test_before_after_smoke():
    """The same tree on both sides: every figure is printed with its ratio."""
    out = run_script("before_after", "--before", str(ROOT), "--quick", "--rounds", "1", "--steps", "100",
                     "--updates", "1")  # fmt: skip
    value = rf"{NUMBER}(?:e[-+]\d+)?"
    for figure in ("env agent-steps/s", "vec env agent-steps/s", "update ms", "eval s/episode"):
        assert re.search(rf"^{re.escape(figure)} +{value} +{value} +\d+\.\d\d +\d+% / \d+%$", out, re.M), out


def test_eval_speed_smoke():
    out = run_script("eval_speed", "--agents", "4", "--episodes", "1", "--methods", "learned", "yield")
    for name in ("learned", "yield"):
        assert re.search(rf"^ *{name} +4 +\d+\.\d{{3}} +\d+ +[\d,]+ +\d+\.\d$", out, re.M), out


def test_guide_collisions_smoke():
    out = run_script("guide_collisions", "--episodes", "1", "--maps", "env1")
    for guide in ("astar", "local-astar", "yield"):
        assert re.search(rf"^env1 +{guide} +{NUMBER}% +{NUMBER}% +{NUMBER}$", out, re.M), out


def test_imitation_accuracy_smoke():
    out = run_script(
        "imitation_accuracy", "--smoke", "--shield", "--obs-extras", "none", "cost_to_go,neighbour_motion"
    )
    cell = rf"{NUMBER} / +{NUMBER} / +{NUMBER}"
    for teacher in ("pibt", "lacam", "pibt-local"):
        for extras, size in (("none", 279), ("cost_to_go,neighbour_motion", 441)):
            head = f"== teacher {teacher}, obs extras {extras} ({size} values), seed 0"
            assert head in out, out
            block = out.split(head)[1].split("== teacher")[0]
            # round 0 teacher-driven, round 1 actor-driven; accuracies are percentages (or nan: no such state)
            rounds = re.findall(rf"^ +(\d) (teacher|actor) +(\d+) +{NUMBER} \|(.*)$", block, re.M)
            assert [(r[0], r[1]) for r in rounds] == [("0", "teacher"), ("1", "actor")], block
            assert int(rounds[1][2]) > int(rounds[0][2]) > 0  # the data set grows
            # actor, yield, teacher, then the actor and the teacher behind the shield: no collision there
            rows = dict(re.findall(rf"^K=4 +(.+?) +({cell})$", block, re.M))
            names = ["actor mlp", "actor+shield mlp", "yield", teacher, f"{teacher}+shield"]
            assert sorted(rows) == sorted(names), block
            for name in ("actor+shield mlp", f"{teacher}+shield"):
                assert float(rows[name].split("/")[2]) == 0.0, rows
            assert "actor mlp after this round" in block


def test_imitation_accuracy_smoke_architectures():
    # one teacher-driven round: every actor is fitted on the same states, then each is evaluated
    out = run_script(
        "imitation_accuracy",
        "--smoke",
        "--shield",
        "--teachers",
        "pibt-local",
        "--rounds",
        "1",
        "--arch",
        "mlp",
        "cnn",
        "mlp:8,8",
    )
    assert out.count("== teacher pibt-local") == 1, out
    rounds = re.findall(rf"^ +0 teacher +(\d+) +{NUMBER} \|.* actor (\S+) \((\d+) weights\)", out, re.M)
    assert [r[1] for r in rounds] == ["mlp", "cnn", "mlp:8,8"], out
    assert len({r[0] for r in rounds}) == 1  # the same data set
    # hidden layers: --net (16 in the smoke) unless given; 279 inputs, 9 actions
    assert int(rounds[0][2]) == 279 * 16 + 16 + 16 * 9 + 9
    assert int(rounds[2][2]) == 279 * 8 + 8 + 8 * 8 + 8 + 8 * 9 + 9
    for spec in ("mlp", "cnn", "mlp:8,8"):
        shielded = rf"^K=4 +actor\+shield {re.escape(spec)} +{NUMBER} / +{NUMBER} / +0\.0$"
        assert re.search(shielded, out, re.M), out
    bad = subprocess.run(
        [sys.executable, str(BENCHMARKS / "imitation_accuracy.py"), "--smoke", "--arch", "rnn"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    allowed = "['mlp', 'cnn', 'greedy_prior']"
    assert bad.returncode == 2 and f"--arch 'rnn': actor_arch must be one of {allowed}" in bad.stderr


def test_map_components_smoke():
    out = run_script("map_components", "--sizes", "64", "--peer-max", "64")
    assert re.search(r"^ +64x64 +\d+\.\d{3} +\d+\.\d{3} +\d+\.\d{2} +\d+x$", out, re.M), out


def test_discrete_relaxation_smoke():
    out = run_script("discrete_relaxation", "--steps", "1200", "--seeds", "0")
    assert re.search(r"^random policy: on-target rate (0|1)\.\d{3}$", out, re.M), out
    for scheme in ("gaussian_argmax", "gumbel_softmax"):
        assert re.search(rf"^{scheme} +seed 0: on-target rate (0|1)\.\d{{3}} \(\d+ s\)$", out, re.M), out
        assert re.search(rf"^{scheme} +mean (0|1)\.\d{{3}} \+- 0\.000 over 1 seeds$", out, re.M), out


@pytest.mark.slow  # paper-sized updates (batch 1024, critic 4 x 512): 12 s alone, over 20 s on a busy machine
def test_train_throughput_smoke():
    out = run_script("train_throughput", "--updates", "1", "--agents", "3", "--threads", "1")
    for algo in ("maddpg", "matd3"):
        row = re.search(rf"^{algo} +3((?: +{NUMBER}%?){{8}})$", out, re.M)
        assert row, out
        figures = [float(v.rstrip("%")) for v in row.group(1).split()]
        assert all(v > 0 for v in figures), row.group(0)  # rates, FLOPs, shares, cost ratio
    precision = re.findall(
        rf"^ 3 (float32|bfloat16) +({NUMBER}) +({NUMBER}) +({NUMBER}) +({NUMBER})$", out, re.M
    )
    assert [p[0] for p in precision] == ["float32", "bfloat16"], out
    assert float(precision[0][3]) == 1.0 and all(float(v) > 0 for p in precision for v in p[1:]), out
    sizes = [
        float(b)
        for b in re.findall(rf"^  .+? +({NUMBER}) B  -> 1 M joint transitions: +{NUMBER} GB$", out, re.M)
    ]
    assert len(sizes) == 3, out
    # SB3's layout > one stored observation > the exact uint8 lattice (the default)
    assert sizes[0] > sizes[1] > sizes[2] > 0


def test_soak_smoke():
    out = run_script(
        "soak", "--steps", "3000", "--every", "500", "--checkpoint-freq", "1000", "--buffer-size", "100"
    )
    samples = re.findall(
        rf"^ +(\d+) steps  RSS +{NUMBER} MiB  open fds +\d+  buffer full (True|False) +\d+ s$", out, re.M
    )
    assert len(samples) >= 6 and samples[-1][1] == "True", out  # 3000 / 500 samples, the buffer filled
    assert re.search(
        r"^3000 agent-steps in \d+ s \(\d+ agent-steps/s\), checkpoint every 1000, 3 kept on disk$", out, re.M
    )
    assert re.search(
        rf"^RSS after the buffer is full: {NUMBER} \.\. {NUMBER} MiB, slope {NUMBER} MiB", out, re.M
    ), out
    assert re.search(r"^open file descriptors: first sample \d+, last sample \d+$", out, re.M), out


def test_tune_reward_weights_smoke():
    args = ["--seeds", "0", "--eval-episodes", "2"]
    for item in TINY_TRAINING:
        args += ["--set", item]
    out = run_script("tune_reward_weights", *args)
    assert "config configs/quickstart.yaml, 160 timesteps, training seeds [0]" in out, out
    cell = rf"{NUMBER} ± {NUMBER}"
    for label in ("paper defaults", r"no expert term \(k3=k4=0\)"):
        ratio = rf"(n/a \(paper 0\)|{NUMBER}×)"
        row = rf"^\| {label} \| {cell} \| {cell} \| {cell} \| {NUMBER} \| {ratio} \| {NUMBER}× \|$"
        assert re.search(row, out, re.M), out
    assert "no expert term (k3=k4=0): k1=10, k2=0.2, k3=0, k4=0, k5=0.8, s1=5, s2=-0.2" in out


def test_learning_table_smoke(tmp_path: Path):
    runs = {}
    for method in ("astar", "yield", "random"):
        runs[method] = tmp_path / method
        argv = ["evaluate", method, "--maps", "env1", "env2", "--agents", "2", "--episodes", "2"]
        assert cli_main([*argv, "--out", str(runs[method])]) == 0
    guides = f"{runs['astar']},{runs['yield']}"
    out = run_script(
        "learning_table", "--agents", "2", "--metrics", "success", "on target",
        "--group", f"guides={guides}", "--group", f"random={runs['random']}", "--compare", "guides", "random",
    )  # fmt: skip
    metrics = {}
    for method, folder in runs.items():
        data = json.loads((folder / "eval.json").read_text())
        metrics[method] = {m["map_name"]: m for m in data["metrics"]}
    for name, key in (("success", "success_rate"), ("on target", "on_target_share")):
        assert f"2 agents, {name}:" in out
        # the cells, recomputed from the eval.json files: mean ± std (population) over the runs, in %
        cells = []
        for map_name in ("env1", "env2"):
            a, y = (metrics[m][map_name][key] for m in ("astar", "yield"))
            cells.append(f"{50 * (a + y):.0f} ± {50 * abs(a - y):.0f} %")
        assert f"| guides | {cells[0]} | {cells[1]} |" in out, out
        r = [f"{100 * metrics['random'][m][key]:.0f} %" for m in ("env1", "env2")]
        assert f"| random | {r[0]} | {r[1]} |" in out, out
    # 2 vs 1 runs: 3 splits, so p is 1/3, 2/3 or 1
    ps = re.findall(
        r"^guides ahead of random \(mean over maps, 2 vs 1 runs\): one-sided permutation p = (\S+)$",
        out,
        re.M,
    )
    assert len(ps) == 2 and all(min(abs(float(p) - v) for v in (1 / 3, 2 / 3, 1.0)) < 1e-4 for p in ps), out
