"""``python -m sb3_mapf.models``: list the shipped models, check them, or ship a training run.

python -m sb3_mapf.models list
python -m sb3_mapf.models check                      # every shipped file against its SHA-256
python -m sb3_mapf.models ship RUN_DIR NAME [--out-dir DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sb3_mapf import models


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sb3_mapf.models", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the shipped models: name, file, description, how they were made")
    commands.add_parser("check", help="check every shipped file against the registry's SHA-256")
    ship = commands.add_parser("ship", help="write a run's inference copy and config as registry entry NAME")
    ship.add_argument("run", type=Path, help="the training run directory (model.zip, config.yaml)")
    ship.add_argument("name", help=f"registry entry: {', '.join(models.names())}")
    ship.add_argument(
        "--out-dir", type=Path, default=models.HERE, help="default: the package's models folder"
    )
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            for entry in models.MODELS.values():
                print(f"{models.PREFIX}{entry.name}  ({entry.file}, sha256 {entry.sha256})")
                print(f"  {entry.description}\n  made by: {entry.command}")
        elif args.command == "check":
            for name in models.names():
                print(f"{models.PREFIX}{name}: {models.path(name)} OK")
        else:
            from sb3_mapf.models.shipping import ship as ship_run

            out = ship_run(args.run, args.name, args.out_dir)
            print(f"wrote {out['file']} ({out['bytes']} bytes) and {out['config']}")
            print(f'sha256="{out["sha256"]}"  # the registry entry in sb3_mapf/models/__init__.py')
    except (ValueError, FileNotFoundError) as exc:
        print(f"python -m sb3_mapf.models: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
