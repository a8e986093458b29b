"""A stand-in for the clip renderer, for tests of the clip queue's order and bookkeeping.

Runs in the clip service's worker processes in place of ``_render_job``: it
takes the same arguments, waits ``RENDER_S`` (long enough that queued work
really queues behind it) and writes a placeholder file. What the queue does
is then seen in a second or two, on a machine of any load, where real renders
(0.5 CPU-s each, at idle priority) took up to minutes.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

RENDER_S = 0.15


def fake_render_job(
    domain: str,
    variant: str,
    item: dict[str, Any],
    settings: dict[str, Any],
    path: str,
    renderer: str,
    metadata: dict[str, Any],
    folder: str,
) -> dict[str, float]:
    time.sleep(RENDER_S)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"placeholder clip\n")
    return {"frames": 0.0, "render_s": RENDER_S, "encode_s": 0.0, "setup_s": 0.0}
