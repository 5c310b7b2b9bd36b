"""Bad input, tried with hypothesis: map files, configs and model files that are malformed, truncated,
of the wrong type or corrupted give one clear error naming the place, never a crash deep inside."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, load, make_vec_env
from sb3_mapf.config import ConfigError, ExperimentConfig, load_config
from sb3_mapf.envs import MapFormatError, load_map, parse_map
from sb3_mapf.maddpg.model_file import ModelFileError

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
GOOD_MAP = "type octile\nheight 4\nwidth 5\nmap\n.....\n.@@..\n..@..\n.....\n"


# --------------------------------------------------------------------------- map files


def _check_map_error(exc: MapFormatError, source: str, n_lines: int) -> None:
    message = str(exc)
    assert message.startswith(source), message
    for line in re.findall(r"line (\d+)", message):
        assert 1 <= int(line) <= n_lines + 1, message


@FAST
@given(cut=st.integers(0, len(GOOD_MAP)), pos=st.integers(0, len(GOOD_MAP) - 1), char=st.characters())
def test_truncated_or_mutated_map_text(cut, pos, char):
    for text in (
        GOOD_MAP[:cut],
        GOOD_MAP[:pos] + char + GOOD_MAP[pos + 1 :],
        GOOD_MAP[:pos] + GOOD_MAP[pos + 1 :],
    ):
        try:
            grid = parse_map(text, source="m.map")
        except MapFormatError as exc:
            _check_map_error(exc, "m.map", len(text.splitlines()))
        else:  # whatever parses is a valid map of the declared size (header keys in any case)
            height = re.search(r"height\s+(\d+)", text, re.IGNORECASE)
            width = re.search(r"width\s+(\d+)", text, re.IGNORECASE)
            assert grid.blocked.shape == (int(height.group(1)), int(width.group(1)))
            assert (~grid.blocked).any()


@FAST
@given(
    height=st.one_of(st.integers(-3, 6), st.text(max_size=4)),
    width=st.one_of(st.integers(-3, 6), st.text(max_size=4)),
    rows=st.lists(st.text(alphabet=".@TGSWx \t", max_size=7), max_size=7),
)
def test_wrong_header_types_and_grid_shapes(height, width, rows):
    text = f"type octile\nheight {height}\nwidth {width}\nmap\n" + "\n".join(rows) + "\n"
    try:
        grid = parse_map(text, source="bad.map")
    except MapFormatError as exc:
        _check_map_error(exc, "bad.map", len(text.splitlines()))
    else:
        assert grid.blocked.shape == (int(height), int(width)) and len(rows) >= int(height)


@FAST
@given(data=st.binary(max_size=200))
def test_map_file_with_arbitrary_bytes(tmp_path, data):
    path = tmp_path / "junk.map"
    path.write_bytes(data)
    try:
        load_map(path)
    except MapFormatError as exc:
        assert str(path) in str(exc), str(exc)


def test_map_file_that_is_not_text(tmp_path):
    path = tmp_path / "binary.map"
    path.write_bytes(b"type octile\nheight 1\nwidth 1\nmap\n\xff\xfe\n")
    with pytest.raises(MapFormatError, match=r"binary\.map.*not a text file"):
        load_map(path)


# --------------------------------------------------------------------------- configs

SECTIONS = {name: field.annotation for name, field in ExperimentConfig.model_fields.items()}


def _numeric_text(text: str) -> bool:
    # PyYAML reads `1e-3` as the string "1e-3" (YAML 1.1 wants a dot), so numeric strings are numbers
    # to the config on purpose; only non-numeric text is a wrong value.
    try:
        float(text)
    except ValueError:
        return False
    return True


WRONG_VALUES = st.one_of(
    st.text(min_size=1, max_size=5).filter(lambda s: not _numeric_text(s)),
    st.lists(st.integers(), max_size=2),
    st.dictionaries(st.text(min_size=1, max_size=3), st.integers(), min_size=1, max_size=2),
)


@FAST
@given(
    section=st.sampled_from(sorted(SECTIONS)), key=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1)
)
def test_unknown_key_names_its_path(tmp_path, section, key):
    model = SECTIONS[section]
    if section == "name" or key in getattr(model, "model_fields", {}):
        return
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({section: {key: 1}}))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and f"{section}.{key}: unknown key {key!r}" in message


NUMERIC_KEYS = [
    ("train", "total_timesteps"),
    ("train", "n_envs"),
    ("train", "checkpoint_freq"),
    ("env", "n_agents"),
    ("env", "max_steps"),
    ("algo", "batch_size"),
    ("algo", "learning_rate"),
    ("eval", "episodes"),
    ("curriculum", "growth_steps"),
]


@FAST
@given(where=st.sampled_from(NUMERIC_KEYS), value=WRONG_VALUES)
def test_wrong_type_names_the_key_path(tmp_path, where, value):
    section, key = where
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({section: {key: value}}))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert f"{section}.{key}" in str(info.value) and str(path) in str(info.value)
    with pytest.raises(ConfigError, match=re.escape(f"{section}.{key}")):
        load_config(None, [f"{section}.{key}={yaml.safe_dump(value, default_flow_style=True).strip()}"])


@FAST
@given(text=st.text(max_size=80))
def test_config_file_with_arbitrary_text(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    try:
        load_config(path)
    except ConfigError as exc:
        assert str(path) in str(exc)


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("train:\n  seed: 1\n  n_envs: [1, 2\nalgo: {}\n")
    with pytest.raises(ConfigError, match=r"(?s)c\.yaml: not valid YAML.*line 3, column 11"):
        load_config(path)


# --------------------------------------------------------------------------- model files


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2, obs_dim=6)
    model = MADDPG("MlpPolicy", venv, learning_starts=10, batch_size=8, buffer_size=100, seed=0, device="cpu",
                   policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8])))  # fmt: skip
    model.learn(40)
    path = tmp_path_factory.mktemp("m") / "model.zip"
    model.save(path)
    return path


def test_good_model_loads_and_fits_its_env(model_file):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=2, obs_dim=6)
    model = load(model_file, env=venv)
    assert model.num_timesteps == 40 and model.observation_space.shape == (6,)


@FAST
@given(cut=st.floats(0.0, 0.999))
def test_truncated_model_file(tmp_path, model_file, cut):
    data = model_file.read_bytes()
    path = tmp_path / "cut.zip"
    path.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(ModelFileError, match=re.escape(str(path))):
        load(path)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.floats(0.0, 0.999), flip=st.integers(1, 255))
def test_corrupted_model_file(tmp_path, model_file, where, flip):
    data = bytearray(model_file.read_bytes())
    data[int(len(data) * where)] ^= flip
    path = tmp_path / "bad.zip"
    path.write_bytes(bytes(data))
    try:
        model = load(path)
    except ModelFileError as exc:
        assert str(path) in str(exc)
    else:  # a flip in zip padding/metadata that no check covers must still give the same model
        assert model.num_timesteps == 40


def test_model_file_that_is_not_a_model(tmp_path):
    path = tmp_path / "other.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "hello")
    with pytest.raises(ModelFileError, match=r"other\.zip: not an SB3 model \(no data, policy\.pth"):
        load(path)
    with pytest.raises(FileNotFoundError, match="missing.zip' not found"):
        load(tmp_path / "missing.zip")


def test_model_for_another_observation_size(model_file):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=2, obs_dim=9)
    with pytest.raises(ModelFileError, match=r"observations of shape \(6,\), the env gives \(9,\)"):
        load(model_file, env=venv)
    venv3 = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=3, obs_dim=6)
    with pytest.raises(ModelFileError, match="trained with 2 agents per env copy"):
        load(model_file, env=venv3)
    model = load(model_file)
    with pytest.raises(ValueError, match="observation"):
        model.predict(np.zeros((2, 9), dtype=np.float32))
