"""Suite-wide settings.

Torch's default thread count equals the core count; on the 2-core CI machines the small
networks of these tests run many times slower when the threads oversubscribe the cores
(and subprocesses started by tests inherit the environment variable below).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402  (after OMP_NUM_THREADS so that the setting takes)

torch.set_num_threads(1)
