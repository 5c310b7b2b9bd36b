"""Files from elsewhere cost what their size justifies and fail in one line.

Each test reproduces one way a small crafted input used to exhaust memory, run for minutes, echo a
file or end in a traceback (the table in docs/RELIABILITY.md). The bounds are in
:mod:`sb3_mapf.untrusted`.
"""

from __future__ import annotations

import errno
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fuzz_files import ExecPayload, declare_size

from sb3_mapf.cli import main
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.envs import maps
from sb3_mapf.maddpg.model_file import ModelFileError, read_archive, read_model_bytes
from sb3_mapf.training.atomic import atomic_write
from sb3_mapf.untrusted import MAX_JSON_BYTES, MAX_YAML_NODES, DiskFullError, load_yaml, quote

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "configs" / "quickstart.yaml"


def alias_bomb(levels: int = 9, width: int = 10) -> str:
    """``width ** levels`` strings in a few hundred bytes: each level repeats the one above."""
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels)]
    return "\n".join(lines) + f"\neval:\n  maps: *l{levels - 1}\n"


def test_a_yaml_alias_bomb_is_refused_before_it_is_built(tmp_path):
    text = alias_bomb()
    assert len(text) < 600
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=f"expands to more than {MAX_YAML_NODES} values") as info:
        load_config(path)
    assert len(str(info.value).splitlines()) == 1
    flow = (
        "{"
        + ", ".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10) if i else 'x'}]" for i in range(9))
        + "}"
    )
    with pytest.raises(ConfigError, match="expands to more than"):
        load_config(QUICKSTART, [f"eval.maps={flow}"])


def test_a_recursive_alias_is_refused():
    with pytest.raises(ValueError, match="expands to more than"):
        load_yaml("a: &a [*a]\n", "x.yaml")


def test_yaml_with_a_few_aliases_still_loads():
    assert load_yaml("a: &a [1, 2]\nb: *a\n", "x.yaml") == {"a": [1, 2], "b": [1, 2]}


def test_a_map_error_does_not_echo_the_file(tmp_path, capsys):
    secret = tmp_path / "secret.txt"
    secret.write_text("root:SECRET-HASH:0:0:root:/root:/bin/bash\n")
    code = main(["evaluate", "pretrained:movingai", "--set", f"eval.maps=[{secret}]"])
    err = capsys.readouterr().err
    assert code == 2 and str(secret) in err and "not a MovingAI map" in err
    assert "SECRET" not in err


def test_an_error_quotes_at_most_one_short_line():
    assert quote("a\nb") == "'a\\nb'"  # repr keeps it on one line
    assert quote(RuntimeError("x\ny")) == "RuntimeError('x\\ny')"
    assert len(quote("x" * 10_000)) == 80 and quote("x" * 10_000).endswith("...")
    assert quote(list(range(10**6))) == "<list of 1000000 items>"


@pytest.mark.parametrize("name", ["random-100000-100000-10-s0", "room-20000-20000-4-s0"])
def test_a_generated_map_name_is_checked_for_size_before_anything_is_built(monkeypatch, name):
    def must_not_run(*args, **kwargs):
        raise AssertionError("the generator ran")

    family = name.split("-")[0]
    _, param, convert = maps.MAP_FAMILIES[family]
    monkeypatch.setitem(maps.MAP_FAMILIES, family, (must_not_run, param, convert))
    with pytest.raises(maps.MapFormatError, match=r"cells, more than the 16777216 a map may have"):
        maps.generated_map(name)
    with pytest.raises(maps.MapFormatError, match="more than the 16777216"):
        maps.parse_map("type octile\nheight 5000\nwidth 5000\nmap\n", source="big.map")


def test_the_cli_gives_one_line_for_a_map_too_large(capsys):
    assert main(["evaluate", "pretrained:movingai", "--maps", "random-100000-100000-10-s0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "random-100000-100000-10-s0" in err, err


# --------------------------------------------------------------------------- model zips


def _shipped_model() -> bytes:
    from sb3_mapf import models

    return models.path("movingai").read_bytes()


def test_a_model_zip_declaring_a_2_gib_data_member_is_refused_at_once(tmp_path):
    path = tmp_path / "big.zip"
    path.write_bytes(declare_size(_shipped_model(), "data", 2**31))
    raw, name = read_model_bytes(path)
    with pytest.raises(
        ModelFileError, match=rf"member 'data' declares 2147483648 bytes, more than the {MAX_JSON_BYTES}"
    ):
        read_archive(raw, name)


def test_a_model_zip_bomb_is_refused_before_it_is_decompressed(tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(_shipped_model())) as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info.filename), compress_type=zipfile.ZIP_DEFLATED)
        dst.writestr("extra.pth", b"\0" * 2**26, compress_type=zipfile.ZIP_DEFLATED)  # 64 MiB -> 65 kB
    with pytest.raises(ModelFileError, match="refused as a zip bomb"):
        read_archive(buf.getvalue(), "bomb.zip")


# --------------------------------------------------------------------------- a full disk


def test_a_full_disk_is_one_error_naming_the_directory(tmp_path, monkeypatch):
    target = tmp_path / "f.bin"
    target.write_bytes(b"old")

    def write(fh):
        fh.write(b"x" * 100)
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(
        DiskFullError, match=rf"no space left in {tmp_path}: the write needs more than the 100 bytes"
    ):
        atomic_write(target, write)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.bin"]


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    return done.returncode == 0


@pytest.mark.slow
def test_training_on_a_full_disk_ends_in_one_line(tmp_path):
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "3m"):
        pytest.skip("needs root and mount to make a 3 MB tmpfs")
    try:
        run = [
            sys.executable,
            "-m",
            "sb3_mapf",
            "train",
            "--config",
            str(QUICKSTART),
            "--run-dir",
            str(disk / "run"),
        ]
        for item in ("train.total_timesteps=2000", "train.checkpoint_freq=500", "train.progress_bar=false",
                     "train.verbose=0", "render.enabled=false", "eval.enabled=false"):  # fmt: skip
            run += ["--set", item]
        done = subprocess.run(run, capture_output=True, text=True, timeout=600)
        errors = [line for line in done.stderr.splitlines() if line.strip()]
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr and len(errors) == 1, done.stderr
        assert f"no space left in {disk / 'run'}" in errors[0]
    finally:
        subprocess.run(["umount", str(disk)], check=False)


# --------------------------------------------------------------------------- class names import nothing

_IMPORTS_CHECK = """
import json, sys, zipfile, io
from sb3_mapf import MADDPG
raw = open(sys.argv[1], 'rb').read()
before = set(sys.modules)
try:
    MADDPG.load(io.BytesIO(raw), device='cpu')
    print('loaded')
except ValueError as exc:
    print('error', str(exc).count(chr(10)))
new = set(sys.modules) - before
print(sorted(m for m in new if m.startswith(('sb3_mapf.__main__', 'sb3_mapf.cli', 'torch._dynamo'))))
"""


@pytest.mark.parametrize("name", ["sb3_mapf.__main__:X", "torch:_dynamo.eval_frame.OptimizedModule"])
def test_a_class_name_in_a_model_file_imports_nothing(tmp_path, name):
    """Naming ``sb3_mapf.__main__`` used to import it (running the CLI's main with the host's argv)."""
    with zipfile.ZipFile(io.BytesIO(_shipped_model())) as src:
        members = {n: src.read(n) for n in src.namelist()}
    plain = json.loads(members["sb3_mapf.json"])
    plain["entries"]["policy_class"] = {"$": "class", "v": name}
    members["sb3_mapf.json"] = json.dumps(plain).encode()
    path = tmp_path / "crafted.zip"
    with zipfile.ZipFile(path, "w") as dst:
        for member, data in members.items():
            dst.writestr(member, data)
    out = subprocess.run([sys.executable, "-c", _IMPORTS_CHECK, str(path)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)  # fmt: skip
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "error 0", out.stdout + out.stderr
    assert lines[1] == "[]", f"loading imported {lines[1]}"


# --------------------------------------------------------------------------- one line for every bad model


def _crafted_model(tmp_path: Path, kind: str) -> Path:
    import pickle

    import torch as th

    with zipfile.ZipFile(io.BytesIO(_shipped_model())) as src:
        members = {n: src.read(n) for n in src.namelist()}
    if kind == "deep nesting":
        plain = json.loads(members["sb3_mapf.json"])
        inner = json.dumps(plain["entries"]["observation_space"])
        plain["entries"]["observation_space"] = "@DEEP@"  # json.dumps cannot write 480 levels itself
        deep = '{"$": "list", "v": [' * 480 + inner + "]}" * 480
        members["sb3_mapf.json"] = json.dumps(plain).replace('"@DEEP@"', deep).encode()
    elif kind == "pickled .pth":
        members["policy.pth"] = pickle.dumps(ExecPayload("open('marker', 'w').write('ran')"))
    elif kind == "unknown pytorch_variables key":
        buf = io.BytesIO()
        th.save({"no_such.attribute": th.zeros(1)}, buf)
        members["pytorch_variables.pth"] = buf.getvalue()
    elif kind == "buffer_size 1e9":
        data = json.loads(members["data"])
        data["buffer_size"] = 10**9 * 10**6
        members["data"] = json.dumps(data).encode()
    elif kind == "huge Discrete":
        plain = json.loads(members["sb3_mapf.json"])
        args = {"n": 10**30, "start": 0}
        plain["entries"]["action_space"] = {"$": "space", "type": "Discrete", "args": args, "rng": None}
        members["sb3_mapf.json"] = json.dumps(plain).encode()
    path = tmp_path / "crafted.zip"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as dst:
        for member, data in members.items():
            dst.writestr(member, data)
    return path


CRAFTED = [
    "deep nesting",
    "pickled .pth",
    "unknown pytorch_variables key",
    "buffer_size 1e9",
    "huge Discrete",
]


@pytest.mark.parametrize("kind", CRAFTED)
def test_a_bad_model_file_is_one_line_naming_it(tmp_path, kind, monkeypatch, capsys):
    """Each of these used to end in a traceback (RecursionError, UnpicklingError, AttributeError,
    MemoryError, OverflowError)."""
    from sb3_mapf import load

    monkeypatch.chdir(tmp_path)
    path = _crafted_model(tmp_path, kind)
    with pytest.raises(ModelFileError) as info:
        load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value).strip()
    code = main(["evaluate", str(path), "--maps", "env3", "--agents", "2", "--episodes", "1"])
    if kind == "buffer_size 1e9":
        # acting never fills a replay buffer: evaluate loads the model with a 1-slot one and runs it
        assert code == 0
    else:
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(path) in err, err
    assert not (tmp_path / "marker").exists()
