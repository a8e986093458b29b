"""A domain: a named dataset of items (trajectories) with feature vectors."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from preflab.domains import stimuli
from preflab.enums import StimulusKind


@dataclass(frozen=True)
class Domain:
    """Items of one domain; ``trajectory_id`` ``i`` is row ``i`` of ``features``.

    ``metadata`` is the JSON object of the domain file (see docs/server.md;
    the stimulus keys: :mod:`preflab.domains.stimuli`). ``fingerprint``
    identifies what participants see and rank: the feature matrix and, where
    the domain has them, its media files' digest and its live parameters, so
    that a study can tell when the file it was created with has been replaced
    by different data. ``parameters`` are the per-item parameters a ``live``
    renderer draws from; ``media_dir`` the folder of the items' media files.
    """

    name: str
    features: NDArray[np.float64]
    metadata: dict[str, Any]
    source: str  # the file it was read from, "built-in", or "plugin:<distribution>"
    parameters: NDArray[np.float64] | None = None
    media_dir: Path | None = None
    fingerprint: str = field(init=False)

    def __post_init__(self) -> None:
        features = np.ascontiguousarray(self.features, dtype=np.float64)
        features.setflags(write=False)
        object.__setattr__(self, "features", features)
        digest = hashlib.sha256(features.tobytes())
        # Domains without media or live parameters keep the fingerprint they always had.
        media = self.metadata.get("media")
        if isinstance(media, dict) and media.get("sha256"):
            digest.update(f"\nmedia:{media['sha256']}".encode())
        if self.parameters is not None:
            parameters = np.ascontiguousarray(self.parameters, dtype=np.float64)
            parameters.setflags(write=False)
            object.__setattr__(self, "parameters", parameters)
            if self.stimulus_kind == StimulusKind.live:
                digest.update(b"\nlive:" + parameters.tobytes())
        shape = f"{features.shape[0]}x{features.shape[1]}"
        object.__setattr__(self, "fingerprint", f"{shape}-{digest.hexdigest()[:20]}")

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

    @property
    def stimulus_kind(self) -> StimulusKind | None:
        return stimuli.stimulus_kind(self.metadata)

    @property
    def media_extension(self) -> str | None:
        """The extension of the item's media file (``mp4`` for rendered clips), else None."""
        media = self.metadata.get("media")
        if isinstance(media, dict):
            return str(media["extension"]).lower()
        return "mp4" if self.stimulus_kind == StimulusKind.video and self.has_clips else None

    @property
    def mime_type(self) -> str | None:
        kind, extension = self.stimulus_kind, self.media_extension
        if kind is None or extension is None:
            return None
        return stimuli.mime_type(kind, extension)

    @property
    def has_media_files(self) -> bool:
        """Whether the items' media are files (copied in), not clips rendered on request."""
        return self.media_dir is not None and isinstance(self.metadata.get("media"), dict)

    def media_file(self, trajectory_id: int) -> Path:
        """The media file of one item (for a domain with media files)."""
        assert self.media_dir is not None
        return self.media_dir / stimuli.media_file_name(self.metadata, trajectory_id)

    @property
    def live_renderer(self) -> str | None:
        if self.stimulus_kind != StimulusKind.live:
            return None
        return str(self.metadata["live_renderer"])

    @property
    def live_parameter_names(self) -> list[str] | None:
        live = self.metadata.get("live") or {}
        names = live.get("parameter_names")
        return list(names) if names is not None else None

    @property
    def live_options(self) -> dict[str, Any] | None:
        live = self.metadata.get("live") or {}
        options = live.get("options")
        return dict(options) if options is not None else None

    def live_parameters(self, trajectory_id: int) -> list[float]:
        """The parameters a live renderer draws item ``trajectory_id`` from."""
        assert self.parameters is not None
        return [float(v) for v in self.parameters[trajectory_id]]

    @property
    def inspector(self) -> str | None:
        """The 3-D inspector that can show this domain's items (``viser``), else None."""
        value = self.metadata.get("inspector")
        return str(value) if value else None

    def accepts_variant(self, variant: str) -> bool:
        # A domain without variants shows nothing variant-specific, so a variant is
        # only a label of the task (the synthetic stand-ins, imported recordings and
        # the RQ2 domains accept any label).
        if not self.variants:
            return True
        return variant in self.variants
