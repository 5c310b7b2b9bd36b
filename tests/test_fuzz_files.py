"""Every reader of files from elsewhere, fuzzed: mutations of the project's own valid files must load or
fail in one line, run no payload and touch no file outside their directory (``tests/fuzz_files.py``).

The suite runs :data:`CASES` cases (20 of each loader and mutation kind: model zip, checkpoint, buffer,
YAML config, ``.map``, ``.scen`` x truncate, flip, deepen, swap, inflate); the soak of
docs/RELIABILITY.md runs the same harness with ``--cases 10000``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fuzz_files  # noqa: E402

CASES = 20 * len(fuzz_files.LOADERS) * len(fuzz_files.KINDS)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> Path:
    return fuzz_files.make_seeds(tmp_path_factory.mktemp("seeds"))


def test_the_cases_cover_every_loader_and_kind():
    combos = {tuple(case.split(":")[:2]) for case in fuzz_files.cases(CASES)}
    assert combos == {(lo, k) for lo in fuzz_files.LOADERS for k in fuzz_files.KINDS}


@pytest.mark.slow
def test_every_loader_survives_its_mutated_files(seeds):
    results = fuzz_files.run(CASES, seeds, log=lambda line: None)
    assert len(results) == CASES
    bad = fuzz_files.failures(results)
    assert not bad, "\n".join(f"{r['case']}: {r['outcome']}: {r['message']}" for r in bad)
    outcomes = fuzz_files.summary(results)
    # the mutations reach the readers' checks: every loader refuses some of its cases, loads some
    for loader in fuzz_files.LOADERS:
        refused = sum(c.get("error", 0) for key, c in outcomes.items() if key.startswith(f"{loader}:"))
        assert refused > 0, (loader, outcomes)


def test_the_harness_sees_a_payload_and_a_traceback(seeds, tmp_path, monkeypatch):
    """The checks can fail: a loader that runs the payload, or raises something else, is reported."""
    import pickle

    victim = tmp_path / "victim.txt"
    victim.write_text("victim")
    sandbox = tmp_path / "cases"
    sandbox.mkdir()

    def unpickling_loader(loader, path):
        marker = next(sandbox.iterdir()) / "marker"
        pickle.loads(pickle.dumps(fuzz_files.ExecPayload(f"open({str(marker)!r}, 'w').write('ran')")))

    monkeypatch.setattr(fuzz_files, "load", unpickling_loader)
    assert fuzz_files.run_case("map", "flip", 0, seeds, sandbox, victim)["outcome"] == "payload ran"

    def crashing_loader(loader, path):
        raise KeyError("deep inside numpy")

    monkeypatch.setattr(fuzz_files, "load", crashing_loader)
    assert fuzz_files.run_case("map", "flip", 1, seeds, sandbox, victim)["outcome"] == "traceback (KeyError)"
