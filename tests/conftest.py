"""Suite-wide settings: one torch thread, and deterministic hypothesis examples in CI.

Torch's default thread count equals the core count; on the 2-core CI machines the small
networks of these tests run many times slower when the threads oversubscribe the cores
(and subprocesses started by tests inherit the environment variable below).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402  (after OMP_NUM_THREADS so that the setting takes)
from hypothesis import settings  # noqa: E402

torch.set_num_threads(1)

# In CI the property tests draw the same examples every run: a submission must not pass or fail
# by luck. Locally they explore new examples each run (and keep failures in .hypothesis/).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") == "true":
    settings.load_profile("ci")
