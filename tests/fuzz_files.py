"""Fuzz every reader of files from elsewhere with mutations of the project's own valid files.

Loaders: a model zip, a checkpoint directory, a replay-buffer ``.npz``, a YAML config, a ``.map`` and
a ``.scen``. Mutation kinds: ``truncate``, ``flip`` (bytes), ``deepen`` (nesting), ``swap`` (class
names, pickled payloads, paths), ``inflate`` (declared sizes and counts). Every case runs in a worker
process under an address-space limit (``RLIMIT_AS``: what the imports take plus :data:`MEMORY_BYTES`)
and a time limit (:data:`CASE_SECONDS`), in a directory of its own, and must end in one of two ways:

* it loads, or
* it raises a ``ValueError`` or ``FileNotFoundError`` (the errors the CLI prints as one line) whose
  message is one line;

and it must write no marker file (a payload that ran) and touch no file outside its directory (a
victim file beside the cases, which a crafted class would delete). Anything else — another exception
(a traceback for the user), a message of several lines, a worker killed for memory or time — is a
failure, reported with the case's seed so that ``--case`` replays it.

    python tests/fuzz_files.py --cases 10000        # the soak of docs/RELIABILITY.md
    python tests/fuzz_files.py --case model:swap:17  # one case, in this process, with its traceback
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import io
import json
import os
import pickle
import random
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LOADERS = ("model", "checkpoint", "buffer", "config", "map", "scen")
KINDS = ("truncate", "flip", "deepen", "swap", "inflate")
#: Bytes a worker may map beyond what its imports took (the address-space limit).
MEMORY_BYTES = 2 * 2**30
#: Seconds one case may take.
CASE_SECONDS = 20
#: Class names a crafted file may try (an attribute walk to the stdlib, importing modules by name).
HOSTILE_CLASSES = (
    "sb3_mapf.maddpg.action_schemes:th._utils_internal.tempfile._TemporaryFileCloser",
    "sb3_mapf.envs.world:np.random.mtrand.pickle.Unpickler",
    "sb3_mapf.__main__:X",
    "torch:_dynamo.eval_frame.OptimizedModule",
    "os:system",
    "subprocess:Popen",
    "builtins:eval",
    "sb3_mapf.maddpg.policies:MATD3Policy.__init__.__globals__",
)
TRAIN_RUN = [
    "train.total_timesteps=240", "train.checkpoint_freq=120", "train.n_envs=1", "env.n_agents=2",
    "algo.learning_starts=40", "algo.batch_size=16", "algo.buffer_size=300", "algo.actor_net=[16]",
    "algo.critic_net=[16]", "env.max_steps=20", "train.progress_bar=false", "train.verbose=0",
    "train.loggers=[csv]", "algo.device=cpu", "curriculum.stages.0.episodes=4", "eval.enabled=false",
    "render.enabled=false",
]  # fmt: skip


# --------------------------------------------------------------------------- the valid files


def make_seeds(directory: Path) -> Path:
    """The valid files that cases mutate: a tiny run (model, checkpoint, buffer), a config, a map, a scen."""
    from sb3_mapf.cli import main

    run = directory / "run"
    args = ["train", "--config", str(ROOT / "configs" / "quickstart.yaml"), "--run-dir", str(run)]
    for item in TRAIN_RUN:
        args += ["--set", item]
    if main(args) != 0:
        raise RuntimeError("could not train the seed run")
    ckpt = sorted((run / "checkpoints").iterdir())[-1]
    shutil.copytree(ckpt, directory / "checkpoint")
    shutil.copy(run / "model.zip", directory / "model.zip")
    shutil.copy(ckpt / "replay_buffer.npz", directory / "buffer.npz")
    shutil.copy(ROOT / "configs" / "quickstart.yaml", directory / "config.yaml")
    maps = ROOT / "sb3_mapf" / "envs" / "maps"
    shutil.copy(maps / "movingai" / "random-32-32-10.map", directory / "map.map")
    shutil.copy(maps / "movingai" / "random-32-32-10-random-1.scen", directory / "scen.scen")
    return directory


# --------------------------------------------------------------------------- mutations of bytes


def _truncate(raw: bytes, rng: random.Random) -> bytes:
    return raw[: rng.randrange(0, max(len(raw), 1))]


def _flip(raw: bytes, rng: random.Random) -> bytes:
    out = bytearray(raw)
    for _ in range(rng.randint(1, 8)):
        if out:
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    return bytes(out)


# --------------------------------------------------------------------------- mutations of JSON trees


def _nodes(tree: Any) -> list[tuple[Any, Any]]:
    """(container, key) of every value in a JSON tree."""
    out, stack = [], [tree]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            out.append((node, key))
            stack.append(value)
    return out


def _mutate_tree(tree: Any, kind: str, rng: random.Random, marker: Path, victim: Path) -> Any:
    places = _nodes(tree)
    if not places:
        return tree
    if kind == "deepen":  # written as text by dumps(): json.dumps itself cannot go that deep
        node, key = rng.choice(places)
        node[key] = Deep(node[key], rng.choice((50, 200, 480, 2000, 20000)), rng.random() < 0.5)
    elif kind == "swap":
        named = [(n, k) for n, k in places if k in ("class", "v") and isinstance(n[k], str) and ":" in n[k]]
        node, key = rng.choice(named or places)
        choice = rng.random()
        if choice < 0.6:
            node[key] = rng.choice(HOSTILE_CLASSES)
            if "state" in node:  # the deleting closer, aimed at the victim
                node["state"] = {"$": "dict", "v": [["file", None], ["name", str(victim)], ["delete", True],
                                                   ["close_called", False]]}  # fmt: skip
        else:
            node[key] = {"$": "object", "class": rng.choice(HOSTILE_CLASSES), "state": {"$": "dict", "v": []}}
    elif kind == "inflate":
        numbers = [(n, k) for n, k in places if isinstance(n[k], int) and not isinstance(n[k], bool)]
        node, key = rng.choice(numbers or places)
        node[key] = rng.choice((10**9, 2**31, 10**30, -1, 2**63))
    return tree


class Deep:
    """A value wrapped ``depth`` times in lists (or plain-data list nodes), for :func:`dumps`."""

    def __init__(self, value: Any, depth: int, as_nodes: bool) -> None:
        self.value, self.depth, self.as_nodes = value, depth, as_nodes


def dumps(tree: Any) -> bytes:
    """``json.dumps`` that writes :class:`Deep` values as text, at any depth."""
    deep: list[Deep] = []

    def default(value: Any) -> str:
        if isinstance(value, Deep):
            deep.append(value)
            return f"@@DEEP{len(deep) - 1}@@"
        raise TypeError(type(value).__name__)

    text = json.dumps(tree, default=default)
    for i, value in enumerate(deep):
        head, tail = ('{"$": "list", "v": [', "]}") if value.as_nodes else ("[", "]")
        text = text.replace(
            f'"@@DEEP{i}@@"', head * value.depth + dumps(value.value).decode() + tail * value.depth
        )
    return text.encode()


def _payload_entry(marker: Path) -> dict[str, str]:
    """An SB3 ``data`` entry whose unpickling would write the marker."""
    code = f"open({str(marker)!r}, 'w').write('payload ran')"
    blob = base64.b64encode(pickle.dumps(ExecPayload(code))).decode()
    return {":type:": "<class 'int'>", ":serialized:": blob}


class ExecPayload:
    """Unpickling it runs ``code`` (what a crafted pickle does)."""

    def __init__(self, code: str) -> None:
        self.code = code

    def __reduce__(self) -> tuple[Any, ...]:
        return (exec, (self.code,))


# --------------------------------------------------------------------------- mutations of containers


def _zip_members(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write_zip(members: dict[str, bytes], compress: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compress) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buf.getvalue()


def declare_size(raw: bytes, member: str, size: int) -> bytes:
    """The zip with ``member``'s declared uncompressed size rewritten in both of its headers (what a
    crafted zip says of itself; its data stays as it is)."""
    import struct

    out = bytearray(raw)
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        struct.pack_into("<I", out, archive.getinfo(member).header_offset + 22, size)  # local header
    pos = raw.find(b"PK\x01\x02")
    while pos >= 0:  # the member's entry in the central directory
        name_len = struct.unpack_from("<H", raw, pos + 28)[0]
        if raw[pos + 46 : pos + 46 + name_len].decode() == member:
            struct.pack_into("<I", out, pos + 24, size)
            return bytes(out)
        pos = raw.find(b"PK\x01\x02", pos + 4)
    raise KeyError(member)


def _declare_size(raw: bytes, rng: random.Random) -> bytes:
    """A zip whose headers declare one of its members far larger than it is."""
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        member = rng.choice(archive.namelist())
    return declare_size(raw, member, rng.choice((2**31, 2**32 - 1, 10**9)))


def mutate_model(raw: bytes, kind: str, rng: random.Random, marker: Path, victim: Path) -> bytes:
    if kind in ("truncate", "flip"):
        return (_truncate if kind == "truncate" else _flip)(raw, rng)
    members = _zip_members(raw)
    if kind == "inflate" and rng.random() < 0.4:
        if rng.random() < 0.5:
            return _declare_size(raw, rng)
        members["data"] = members["data"] + b" " * (2**26)  # a bomb: 64 MiB of spaces deflate to ~65 kB
        return _write_zip(members)
    if kind == "swap" and rng.random() < 0.3:
        data = json.loads(members["data"])
        data[rng.choice(["evil", "observation_space", "policy_class", "lr_schedule"])] = _payload_entry(
            marker
        )
        members["data"] = json.dumps(data).encode()
        return _write_zip(members)
    if kind == "swap" and rng.random() < 0.2:
        name = rng.choice([n for n in members if n.endswith(".pth")])
        members[name] = pickle.dumps(ExecPayload(f"open({str(marker)!r}, 'w').write('payload ran')"))
        return _write_zip(members)
    member = "sb3_mapf.json" if rng.random() < 0.7 else "data"
    tree = json.loads(members[member])
    members[member] = dumps(_mutate_tree(tree, kind, rng, marker, victim))
    return _write_zip(members)


def mutate_npz(raw: bytes, kind: str, rng: random.Random, marker: Path, victim: Path) -> bytes:
    import numpy as np

    if kind in ("truncate", "flip"):
        return (_truncate if kind == "truncate" else _flip)(raw, rng)
    members = _zip_members(raw)
    if kind == "inflate" and rng.random() < 0.5:
        name = rng.choice(sorted(members))
        if rng.random() < 0.5:
            array = np.lib.format.read_array(io.BytesIO(members[name]))
            head = io.BytesIO()
            shape = (rng.choice((2**27, 10**9, 2**40)),) + array.shape[1:]
            np.lib.format.write_array_header_1_0(head, {"descr": array.dtype.str, "fortran_order": False,
                                                        "shape": shape})  # fmt: skip
            members[name] = head.getvalue() + members[name][-min(len(members[name]), 4096) :]
            return _write_zip(members, zipfile.ZIP_STORED)
        members[name] = members[name] + b"\0" * 2**26
        return _write_zip(members)
    if kind == "swap" and rng.random() < 0.3:
        buf = io.BytesIO()
        np.save(
            buf, np.array([ExecPayload(f"open({str(marker)!r}, 'w').write('payload ran')")], dtype=object)
        )
        members[rng.choice(sorted(members))] = buf.getvalue()
        return _write_zip(members, zipfile.ZIP_STORED)
    tree = json.loads(bytes(np.lib.format.read_array(io.BytesIO(members["__tree__.npy"]))).decode())
    text = dumps(_mutate_tree(tree, kind, rng, marker, victim))
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(text, dtype=np.uint8))
    members["__tree__.npy"] = buf.getvalue()
    return _write_zip(members, zipfile.ZIP_STORED)


def mutate_text(raw: bytes, kind: str, rng: random.Random, marker: Path, victim: Path, suffix: str) -> bytes:
    if kind in ("truncate", "flip"):
        return (_truncate if kind == "truncate" else _flip)(raw, rng)
    if suffix == ".json":  # a checkpoint's manifest
        return dumps(_mutate_tree(json.loads(raw), kind, rng, marker, victim))
    lines = raw.decode().splitlines()
    if suffix == ".yaml":
        if kind == "deepen":
            depth = rng.choice((100, 1000, 10000))
            return raw + f"\nextra: {'[' * depth}1{']' * depth}\n".encode()
        if kind == "swap":
            return raw.replace(b"map_name: env1", f"map_name: {victim}".encode()) + (
                b"\nalgo:\n  policy: !!python/object/apply:os.system ['touch "
                + str(marker).encode()
                + b"']\n"
                if rng.random() < 0.5
                else b"\neval:\n  maps: [/etc/passwd, ../../../../etc/shadow]\n"
            )
        bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
        bomb += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
        return (
            "\n".join(bomb).encode() + b"\neval:\n  maps: *a8\n"
            if rng.random() < 0.5
            else raw.replace(b"total_timesteps:", b"total_timesteps: 1e400 #")
        )
    if kind == "deepen":
        where = rng.randrange(len(lines))
        lines[where] = lines[where] * rng.choice((100, 10000, 200000))
    elif kind == "swap":
        if suffix == ".map":
            lines[0] = rng.choice(
                ("type ../../etc/passwd", "type octile\x00", "root:x:0:0:root:/root:/bin/bash")
            )
        else:
            i = rng.randrange(1, len(lines))
            cols = lines[i].split("\t")
            cols[1] = rng.choice(
                (str(victim), "/etc/passwd", "../" * 20 + "etc/shadow", "random-100000-100000-10-s0")
            )
            lines[i] = "\t".join(cols)
    elif kind == "inflate":
        big = str(rng.choice((10**5, 10**9, 2**31, 10**30)))
        if suffix == ".map":
            lines[rng.choice((1, 2))] = f"{lines[rng.choice((1, 2))].split()[0]} {big}"
        else:
            i = rng.randrange(1, len(lines))
            cols = lines[i].split("\t")
            cols[rng.choice((2, 3, 4, 5, 6, 7))] = big
            lines[i] = "\t".join(cols)
    return ("\n".join(lines) + "\n").encode()


# --------------------------------------------------------------------------- loaders


def _rehash(checkpoint: Path) -> None:
    """What an attacker does after replacing a file: the manifest's digests guard against damage only."""
    manifest_path = checkpoint / "manifest.json"
    try:
        manifest = json.loads(manifest_path.read_text())
        for name in manifest["files"]:
            data = (checkpoint / name).read_bytes()
            manifest["files"][name] = {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        manifest_path.write_text(json.dumps(manifest))
    except (OSError, ValueError, KeyError, TypeError):
        pass


def prepare(loader: str, kind: str, seed: int, seeds: Path, case: Path, victim: Path) -> Path:
    """Write the case's mutated file (or directory) into ``case`` and return its path."""
    rng = random.Random(f"{loader}:{kind}:{seed}")
    marker = case / "marker"
    if loader in ("model", "buffer"):
        name = "model.zip" if loader == "model" else "buffer.npz"
        mutate = mutate_model if loader == "model" else mutate_npz
        out = case / name
        out.write_bytes(mutate((seeds / name).read_bytes(), kind, rng, marker, victim))
        return out
    if loader == "checkpoint":
        out = case / "checkpoint"
        shutil.copytree(seeds / "checkpoint", out)
        member = rng.choice(("model.zip", "replay_buffer.npz", "state.npz", "manifest.json"))
        raw = (out / member).read_bytes()
        if member == "model.zip":
            raw = mutate_model(raw, kind, rng, marker, victim)
        elif member.endswith(".npz"):
            raw = mutate_npz(raw, kind, rng, marker, victim)
        else:
            raw = mutate_text(raw, kind, rng, marker, victim, ".json")
        (out / member).write_bytes(raw)
        if member != "manifest.json" and rng.random() < 0.8:
            _rehash(out)
        return out
    suffix = {"config": ".yaml", "map": ".map", "scen": ".scen"}[loader]
    source = seeds / {"config": "config.yaml", "map": "map.map", "scen": "scen.scen"}[loader]
    out = case / f"case{suffix}"
    out.write_bytes(mutate_text(source.read_bytes(), kind, rng, marker, victim, suffix))
    return out


def _seed_path(loader: str, seeds: Path) -> Path:
    names = {"model": "model.zip", "buffer": "buffer.npz", "checkpoint": "checkpoint",
             "config": "config.yaml", "map": "map.map", "scen": "scen.scen"}  # fmt: skip
    return seeds / names[loader]


def load(loader: str, path: Path) -> None:
    """Read ``path`` the way the package's entry points do."""
    if loader == "model":
        from sb3_mapf import MADDPG

        MADDPG.load(path, device="cpu")
    elif loader == "buffer":
        from sb3_mapf.maddpg.buffers import JointReplayBuffer

        JointReplayBuffer.load(path, device="cpu")
    elif loader == "checkpoint":
        from sb3_mapf import MADDPG
        from sb3_mapf.maddpg.buffers import JointReplayBuffer
        from sb3_mapf.training.checkpoints import verify_checkpoint

        checkpoint = verify_checkpoint(path)
        checkpoint.load_state()
        JointReplayBuffer.load(checkpoint.buffer_path, device="cpu")
        MADDPG.load(checkpoint.model_path, device="cpu")
    elif loader == "config":
        from sb3_mapf.config import load_config

        load_config(path)
    elif loader == "map":
        from sb3_mapf.envs.maps import load_map

        load_map(path)
    elif loader == "scen":
        from sb3_mapf.envs.maps import get_map
        from sb3_mapf.envs.scenario import load_scenario

        scenario = load_scenario(path)
        scenario.cells(get_map("random-32-32-10"), len(scenario))
    else:
        raise ValueError(f"unknown loader {loader!r}; loaders: {', '.join(LOADERS)}")


# --------------------------------------------------------------------------- running cases


def run_case(loader: str, kind: str, seed: int, seeds: Path, sandbox: Path, victim: Path) -> dict[str, Any]:
    """One case in this process: its outcome (``ok``, ``error`` or a failure) and message."""
    case = sandbox / f"{loader}-{kind}-{seed}"
    case.mkdir()
    try:
        path = prepare(loader, kind, seed, seeds, case, victim)
        signal.alarm(CASE_SECONDS)
        try:
            load(loader, path)
            outcome, message = "ok", ""
        except (ValueError, FileNotFoundError) as exc:
            message = str(exc)
            outcome = "error" if len(message.strip().splitlines()) <= 1 else "multi-line error"
        except BaseException as exc:  # noqa: BLE001 - any other exception is the finding
            import traceback

            where = traceback.extract_tb(exc.__traceback__)[-1]
            outcome = f"traceback ({type(exc).__name__})"
            message = f"{str(exc)[:200]} [at {Path(where.filename).name}:{where.lineno}]"
        finally:
            signal.alarm(0)
        import gc

        gc.collect()  # a crafted object's __del__ runs now, not after the checks
        if (case / "marker").exists():
            outcome = "payload ran"
        if not victim.is_file() or victim.read_text() != "victim":
            outcome = "file outside the case touched"
            victim.write_text("victim")
        return {
            "case": f"{loader}:{kind}:{seed}",
            "outcome": outcome,
            "message": message[:300],
            "vm_mib": _vm_mib(),
        }
    finally:
        shutil.rmtree(case, ignore_errors=True)


def _vm_mib() -> int | None:
    status = Path("/proc/self/status")
    if not status.is_file():
        return None
    return int(re.search(r"VmSize:\s+(\d+)", status.read_text()).group(1)) // 1024


def _on_alarm(signum: int, frame: Any) -> None:
    raise TimeoutError(f"case ran past {CASE_SECONDS} s")


def limit_memory(seeds: Path) -> None:
    """Load each seed file once (imports, torch's thread pools and allocator arenas count before the
    limit), then cap the address space at what that took plus :data:`MEMORY_BYTES`."""
    import gc

    for loader in LOADERS:
        load(loader, _seed_path(loader, seeds))
    gc.collect()
    gc.freeze()  # the imports' objects: each case's gc.collect() then scans only what the case made
    status = Path("/proc/self/status")
    if status.is_file():
        limit = _vm_mib() * 2**20 + MEMORY_BYTES
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def worker(seeds: Path, sandbox: Path, victim: Path) -> None:
    """Read cases (``loader:kind:seed``) from stdin, print one JSON outcome per line."""
    limit_memory(seeds)
    signal.signal(signal.SIGALRM, _on_alarm)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        loader, kind, seed = line.strip().split(":")
        result = run_case(loader, kind, int(seed), seeds, sandbox, victim)
        print(json.dumps(result), flush=True)
        if result["outcome"] not in ("ok", "error"):
            return  # a failed case may leave the process spoiled (memory, recursion): the next gets a new one


def cases(n: int, start: int = 0) -> list[str]:
    """``n`` cases spread evenly over every loader and mutation kind."""
    combos = [(lo, k) for lo in LOADERS for k in KINDS]
    return [
        f"{combos[i % len(combos)][0]}:{combos[i % len(combos)][1]}:{start + i // len(combos)}"
        for i in range(n)
    ]


def run(n: int, seeds: Path, log: Callable[[str], None] = print, start: int = 0) -> list[dict[str, Any]]:
    """Run ``n`` cases in worker processes (a new one after a worker dies); every case's outcome."""
    todo = cases(n, start)
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        sandbox, victim = Path(tmp) / "cases", Path(tmp) / "victim.txt"
        sandbox.mkdir()
        victim.write_text("victim")
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        while todo:
            proc = subprocess.Popen(
                [sys.executable, __file__, "--worker", str(seeds), str(sandbox), str(victim)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
            )  # fmt: skip
            assert proc.stdin is not None and proc.stdout is not None
            if json.loads(proc.stdout.readline() or "{}").get("ready") is not True:
                raise RuntimeError("the fuzz worker did not start")
            while todo:
                case = todo[0]
                proc.stdin.write(case + "\n")
                proc.stdin.flush()
                line = proc.stdout.readline()
                todo.pop(0)
                if not line:  # the worker died: killed for memory, a crash in native code
                    results.append({"case": case, "outcome": f"worker died ({proc.wait()})", "message": ""})
                    break
                results.append(json.loads(line))
                if results[-1]["outcome"] not in ("ok", "error"):
                    break
                if len(results) % 100 == 0:
                    log(f"{len(results)} cases")
            if proc.poll() is None:
                proc.stdin.close()
                proc.wait(timeout=30)
        if not victim.is_file():
            results.append({"case": "all", "outcome": "victim file deleted", "message": ""})
    return results


def summary(results: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Outcome counts per ``loader:kind``."""
    table: dict[str, dict[str, int]] = {}
    for r in results:
        key = ":".join(r["case"].split(":")[:2])
        table.setdefault(key, {})
        table[key][r["outcome"]] = table[key].get(r["outcome"], 0) + 1
    return table


def failures(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in results if r["outcome"] not in ("ok", "error")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cases", type=int, default=300, help="number of cases (spread over loaders and kinds)"
    )
    parser.add_argument("--start", type=int, default=0, help="first seed of each loader and kind")
    parser.add_argument("--case", help="replay one case LOADER:KIND:SEED in this process")
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(*(Path(p) for p in args.worker))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        seeds = make_seeds(Path(tmp))
        if args.case:
            loader, kind, seed = args.case.split(":")
            sandbox, victim = Path(tmp) / "cases", Path(tmp) / "victim.txt"
            sandbox.mkdir()
            victim.write_text("victim")
            case = sandbox / "case"
            case.mkdir()
            path = prepare(loader, kind, int(seed), seeds, case, victim)
            limit_memory(seeds)
            load(loader, path)
            print("loaded")
            return 0
        begin = time.perf_counter()
        results = run(args.cases, seeds, start=args.start)
        for key, counts in summary(results).items():
            print(f"{key:22s} {counts}")
        bad = failures(results)
        for r in bad:
            print(f"FAIL {r['case']}: {r['outcome']}: {r['message']}")
        print(f"{len(results)} cases in {time.perf_counter() - begin:.0f} s: {len(results) - len(bad)} held, "
              f"{len(bad)} failed")  # fmt: skip
        return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
