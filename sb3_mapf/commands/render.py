"""``sb3-mapf render``: one episode as a trajectory picture (PNG, paper style) or an animation (GIF)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import (
    acting_env_kwargs,
    add_model_arguments,
    add_trust_pickle_argument,
    config_for_model,
    fail,
    policy_or_model,
)
from sb3_mapf.config import ConfigError

NAME = "render"
HELP = "Draw one episode of a model (or a scripted policy by name): trajectories .png or animation .gif."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", dest="map_name", default="env1", help="map name or .map file (default env1)")
    parser.add_argument("--agents", type=int, default=4, help="team size (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument(
        "--scen",
        default=None,
        help="MovingAI .scen file (or shipped name): the episode is its first K agents",
    )
    parser.add_argument("--out", type=Path, required=True, help="output file, .png or .gif")
    add_trust_pickle_argument(parser)
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.out.suffix.lower() not in (".png", ".gif"):
        return fail(f"--out must end in .png or .gif, got {str(args.out)!r}")
    if args.agents < 1:
        return fail(f"--agents must be >= 1, got {args.agents}")
    try:
        config = config_for_model(args)
        policy, _ = policy_or_model(args.model, seed=args.seed, trust_pickle=args.trust_pickle)
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        return fail(str(exc))
    from sb3_mapf.evaluation.plots import render_trajectory

    try:
        kwargs = acting_env_kwargs(args, config)
        if args.scen is not None:
            kwargs["scenario"] = args.scen
        path = render_trajectory(
            policy, args.out, map_name=args.map_name, n_agents=args.agents, seed=args.seed, **kwargs
        )
    except ValueError as exc:  # a map, team size or scenario that does not fit: the env says which
        return fail(str(exc))
    print(f"picture: {path}")
    return 0
