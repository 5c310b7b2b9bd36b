"""Record ``tests/data/scheme_reference.npz``: the outcomes of the seeded runs of ``test_maddpg_schemes``.

Run ``python tests/scheme_reference.py --write`` only at a commit known to be right (its runs must
match the previous reference within the test's tolerance); ``--check`` prints each run's largest
deviation from the file, as a fraction of the run's largest value, e.g. under other CPU kernels:
``ATEN_CPU_CAPABILITY=default MKL_ENABLE_INSTRUCTIONS=SSE4_2 python tests/scheme_reference.py --check``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import test_maddpg_schemes as schemes  # noqa: E402


def compute_all() -> dict[str, np.ndarray]:
    out = {}
    for name in schemes.RUNS:
        for key, value in schemes.outcome(schemes.train_run(name)).items():
            out[f"{name}/{key}"] = value
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="overwrite the reference file")
    parser.add_argument("--check", action="store_true", help="print each run's deviation from the file")
    args = parser.parse_args()
    outcomes = compute_all()
    if args.write:
        np.savez_compressed(schemes.REFERENCE, **outcomes)
        print(f"wrote {schemes.REFERENCE}")
    if args.check:
        with np.load(schemes.REFERENCE) as ref:
            for key, value in outcomes.items():
                dev = np.abs(value - ref[key]).max() / np.abs(ref[key]).max()
                print(f"{key:45s} {dev:.3g} of the largest value (tolerance {schemes.RTOL:g})")


if __name__ == "__main__":
    main()
