"""A domain: a named dataset of items (trajectories) with feature vectors."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Domain:
    """Items of one domain; ``trajectory_id`` ``i`` is row ``i`` of ``features``.

    ``metadata`` is the JSON object of the domain file (see docs/server.md).
    ``fingerprint`` identifies the feature matrix, so that a study can tell
    when the file it was created with has been replaced by different data.
    """

    name: str
    features: NDArray[np.float64]
    metadata: dict[str, Any]
    source: str  # the file it was read from, or "built-in"
    fingerprint: str = field(init=False)

    def __post_init__(self) -> None:
        features = np.ascontiguousarray(self.features, dtype=np.float64)
        features.setflags(write=False)
        object.__setattr__(self, "features", features)
        digest = hashlib.sha256(features.tobytes()).hexdigest()[:20]
        object.__setattr__(self, "fingerprint", f"{features.shape[0]}x{features.shape[1]}-{digest}")

    @property
    def dim(self) -> int:
        return int(self.features.shape[1])

    @property
    def n_items(self) -> int:
        return int(self.features.shape[0])

    @property
    def variants(self) -> list[str]:
        return list(self.metadata.get("variants") or [])

    @property
    def synthetic(self) -> bool:
        return bool(self.metadata.get("synthetic", False))

    @property
    def has_clips(self) -> bool:
        return bool(self.metadata.get("has_clips", False))

    @property
    def description(self) -> str:
        return str(self.metadata.get("description") or "")

    def accepts_variant(self, variant: str) -> bool:
        # A domain without clips shows nothing variant-specific, so a variant is
        # only a label of the task (the synthetic stand-ins accept any label).
        if not self.has_clips and not self.variants:
            return True
        return variant in self.variants
