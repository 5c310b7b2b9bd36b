"""``sb3-mapf validate``: run methods on MuJoCo robots beside the training world, same episodes."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from sb3_mapf import methods
from sb3_mapf.commands._common import (
    add_config_arguments,
    add_eval_selection_arguments,
    add_trust_pickle_argument,
    eval_selection,
    fail,
    file_stem,
    model_config_file,
    policy_or_model,
    shipped_models_help,
)
from sb3_mapf.config import ConfigError

NAME = "validate"
HELP = (
    "Validate models or policies on robots simulated by MuJoCo (mass, friction, acceleration limits, "
    "delay, noise) beside the training world; write Markdown, CSV, JSON and a trajectory PNG."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    policies = methods.method_names(methods.POLICY_KINDS)
    parser.add_argument(
        "models",
        nargs="+",
        metavar="MODEL",
        help=f"model .zip, run directory, a shipped model ({shipped_models_help()}), or a policy: "
        f"{', '.join(policies)}",
    )
    parser.add_argument("--engine", default="mujoco", help="physics engine (allowed: mujoco)")
    add_eval_selection_arguments(parser)
    parser.add_argument(
        "--max-accel",
        type=float,
        default=None,
        metavar="M/S2",
        help="acceleration limit per axis, m/s^2 (default: full speed in half an env step; inf: none)",
    )
    parser.add_argument(
        "--speed-limit", type=float, default=None, metavar="M/S", help="largest speed the driver accepts, m/s"
    )
    parser.add_argument(
        "--delay",
        type=int,
        default=None,
        metavar="STEPS",
        help="actuation delay, env steps, in both engines (default: the config's env.action_delay)",
    )
    parser.add_argument(
        "--obs-noise",
        type=float,
        default=None,
        metavar="CELLS",
        help="std of the observed positions, cells, in both engines (default: the config's env.obs_noise)",
    )
    parser.add_argument("--substeps", type=int, default=10, help="MuJoCo steps per env step")
    parser.add_argument(
        "--out", type=Path, default=Path("runs") / "validate", help="directory for the tables and the PNG"
    )
    add_trust_pickle_argument(parser)
    add_config_arguments(parser)


def _config(args: argparse.Namespace):
    """``--config``, else the config.yaml of the first model's run directory, else the defaults: one
    config (env settings, eval episodes) for every method, so they all meet the same episodes."""
    from sb3_mapf.config import load_config

    if args.config is None:
        for spec in args.models:
            run_config = model_config_file(spec)
            if run_config is not None:
                return load_config(run_config, args.overrides)
    return load_config(args.config, args.overrides)


def run(args: argparse.Namespace) -> int:
    from sb3_mapf.envs.dynamics import check_action_delay, check_obs_noise
    from sb3_mapf.validation.mujoco_world import MujocoDynamics, import_mujoco
    from sb3_mapf.validation.validate import ENGINES

    if args.engine not in ENGINES:
        return fail(f"unknown engine {args.engine!r}; allowed: {', '.join(ENGINES)}")
    try:
        import_mujoco()
    except ImportError as exc:
        return fail(str(exc))
    try:
        config = _config(args)
    except ConfigError as exc:
        return fail(str(exc))
    try:
        episodes, agents, seed, maps = eval_selection(args, config)
    except ValueError as exc:
        return fail(str(exc))
    if args.max_accel is not None and not args.max_accel > 0:
        return fail(f"--max-accel must be a positive number of m/s^2 (inf: no limit), got {args.max_accel}")
    try:
        dynamics = MujocoDynamics(
            max_accel=args.max_accel, speed_limit=args.speed_limit, substeps=args.substeps
        )
        # the delay and the noise are the env's (sb3_mapf.envs.dynamics): both engines get them
        if args.delay is not None:
            check_action_delay(args.delay)
        if args.obs_noise is not None:
            check_obs_noise(args.obs_noise)
    except ValueError as exc:
        message = str(exc).replace("action_delay", "--delay").replace("obs_noise", "--obs-noise")
        return fail(message.replace("_", "-"))
    if args.out.exists() and not args.out.is_dir():
        return fail(f"--out {str(args.out)!r} is a file; give a directory for the tables")
    loaded = []
    for spec in args.models:
        try:
            loaded.append(policy_or_model(spec, seed=seed, trust_pickle=args.trust_pickle))
        except (FileNotFoundError, ValueError) as exc:
            return fail(str(exc))
    from sb3_mapf.training.train import eval_env_kwargs
    from sb3_mapf.validation.validate import comparison_markdown, evaluate_engine, save_episode_png

    env_kwargs = eval_env_kwargs(config)
    if args.delay is not None:
        env_kwargs["action_delay"] = args.delay
    if args.obs_noise is not None:
        env_kwargs["obs_noise"] = args.obs_noise
    common = dict(maps=maps, n_agents=agents, episodes=episodes, seed=seed, dynamics=dynamics, **env_kwargs)
    from sb3_mapf.validation.validate import make_engine_env

    try:  # the env's own defaults fill what the config leaves open: ask a built env for its units
        probe = make_engine_env(args.engine, maps[0], agents[0], dynamics, **env_kwargs)
    except ValueError as exc:
        return fail(str(exc))
    robot = probe.world.robot_model()
    print(
        f"{args.engine}: command = direction x {probe.world.speed:.3g} m/s, acceleration limit "
        f"{'none' if math.isinf(robot.max_accel) else f'{robot.max_accel:.4g} m/s^2'}, delay "
        f"{delay_text(probe.action_delay)} steps, position noise {probe.obs_noise} cells, "
        f"{dynamics.substeps} substeps of {robot.timestep:.4g} s"
    )
    pairs = []
    args.out.mkdir(parents=True, exist_ok=True)
    for (policy, label), spec in zip(loaded, args.models, strict=True):
        try:
            train = evaluate_engine(policy, "train", method=label, **common)
            # a fresh policy for the second engine: planners keep state between calls
            policy, _ = policy_or_model(spec, seed=seed, trust_pickle=args.trust_pickle)
            other = evaluate_engine(policy, args.engine, method=label, **common)
            png = args.out / f"validate_{file_stem(label)}_{args.engine}.png"
            save_episode_png(policy, args.engine, maps[0], agents[0], seed, png, **common_png(common))
        except ValueError as exc:  # a map or team size the env cannot use: it says which
            return fail(str(exc))
        pairs.append((train, other))
        for kind, result in (("train", train), (args.engine, other)):
            for name, path in result.write(args.out, stem=f"validate_{file_stem(label)}_{kind}").items():
                print(f"{label} {kind} {name}: {path}")
        print(f"{label} trajectory: {png}")
    table = comparison_markdown(pairs, args.engine)
    print(table)
    (args.out / "validate.md").write_text(table)
    print(f"comparison: {args.out / 'validate.md'}")
    return 0


def common_png(common: dict) -> dict:
    """The episode arguments of the picture: everything but the per-map loop's."""
    return {k: v for k, v in common.items() if k not in ("maps", "n_agents", "episodes", "seed")}


def delay_text(delay: tuple[int, int]) -> str:
    """``(lo, hi)`` steps as the user wrote it: one number when fixed."""
    lo, hi = delay
    return str(lo) if lo == hi else f"{lo}-{hi}"
