"""What a domain shows for its items: the stimulus kinds, their media types and their metadata.

A domain file's metadata declares its kind (``stimulus_kind``) and, depending
on it, where its items come from:

- ``video`` rendered on request by a clip renderer (the robot domains: no
  ``media`` key; clips are MP4);
- ``video``, ``image`` or ``audio`` from files copied in when the domain was
  built or imported: ``media = {"directory", "file_pattern", "extension",
  "count", "sha256"}``, the files ``<directory>/<file_pattern with id>``
  beside the domain file (``directory`` relative to the domain file's folder);
- ``live``: drawn in the browser by the front-end renderer module named by
  ``live_renderer`` from row ``i`` of the file's ``parameters`` array, whose
  columns ``live.parameter_names`` names; ``live.options`` (a JSON object)
  holds what every item shares (e.g. a face's fixed colours).

A domain without any of these keys is video when it has clips and has no
stimulus otherwise (the synthetic domains).
"""

from __future__ import annotations

import re
from typing import Any

from preflab.enums import StimulusKind
from preflab.errors import DomainError

#: File extensions each kind may be served as, with their media type.
MEDIA_TYPES: dict[StimulusKind, dict[str, str]] = {
    StimulusKind.video: {"mp4": "video/mp4", "webm": "video/webm"},
    StimulusKind.image: {
        "png": "image/png",
        "jpg": "image/jpeg",
        "jpeg": "image/jpeg",
        "webp": "image/webp",
    },
    StimulusKind.audio: {
        "wav": "audio/wav",
        "mp3": "audio/mpeg",
        "ogg": "audio/ogg",
        "webm": "audio/webm",
    },
}

#: Media a browser can seek in, which it fetches with range requests.
SEEKABLE_KINDS = (StimulusKind.video, StimulusKind.audio)

# A renderer module name as the front end registers it (e.g. "pylips-face").
_RENDERER = re.compile(r"^[a-z0-9][a-z0-9-]{0,63}$")
# ``{id}`` or ``{id:05d}`` inside a plain file name.
_PATTERN = re.compile(r"^[A-Za-z0-9_.-]*\{id(:0[1-9]d)?\}[A-Za-z0-9_.-]*$")


def mime_type(kind: StimulusKind, extension: str) -> str:
    """The media type of a ``kind`` file ending in ``.extension``; ValueError if not served."""
    try:
        return MEDIA_TYPES[kind][extension.lower()]
    except KeyError:
        allowed = ", ".join(f".{e}" for e in MEDIA_TYPES.get(kind, {}))
        raise ValueError(
            f"{kind} media cannot be .{extension} (allowed: {allowed or 'none'})"
        ) from None


def stimulus_kind(metadata: dict[str, Any]) -> StimulusKind | None:
    """The kind a domain's metadata declares (see the module docstring)."""
    declared = metadata.get("stimulus_kind")
    if declared is not None:
        return StimulusKind(declared)
    return StimulusKind.video if metadata.get("has_clips") else None


def check_stimulus_metadata(metadata: dict[str, Any], where: str) -> None:
    """Raise :class:`DomainError` naming the first stimulus key of ``metadata`` that is wrong."""
    declared = metadata.get("stimulus_kind")
    if declared is not None and declared not in {k.value for k in StimulusKind}:
        kinds = ", ".join(k.value for k in StimulusKind)
        raise DomainError(f"{where}: stimulus_kind {declared!r} is not one of {kinds}")
    kind = stimulus_kind(metadata)
    media = metadata.get("media")
    if media is not None:
        if kind is None or kind == StimulusKind.live:
            raise DomainError(f"{where}: media files need stimulus_kind video, image or audio")
        if not isinstance(media, dict):
            raise DomainError(f"{where}: media must be a JSON object")
        missing = [k for k in ("directory", "file_pattern", "extension", "count") if k not in media]
        if missing:
            raise DomainError(f"{where}: media lacks {missing}")
        try:
            mime_type(kind, str(media["extension"]))
        except ValueError as exc:
            raise DomainError(f"{where}: {exc}") from None
        directory = str(media["directory"])
        if "/" in directory or "\\" in directory or directory in ("", ".", ".."):
            raise DomainError(f"{where}: media directory {directory!r} must be a plain folder name")
        pattern = str(media["file_pattern"])
        if not _PATTERN.match(pattern) or not pattern.endswith(f".{media['extension']}"):
            raise DomainError(
                f"{where}: media file_pattern {pattern!r} must be a file name holding {{id}} "
                f"(or {{id:05d}}) and ending in .{media['extension']}"
            )
        if media["count"] != metadata.get("n_items"):
            raise DomainError(
                f"{where}: media count {media['count']} differs from n_items "
                f"{metadata.get('n_items')}"
            )
    elif kind in (StimulusKind.image, StimulusKind.audio):
        raise DomainError(f"{where}: a domain of {kind} stimuli needs its media files")
    elif kind == StimulusKind.video and not metadata.get("has_clips"):
        raise DomainError(f"{where}: a video domain needs has_clips or media files")
    if kind == StimulusKind.live:
        renderer = metadata.get("live_renderer")
        if not isinstance(renderer, str) or not _RENDERER.match(renderer):
            raise DomainError(
                f"{where}: a live domain must name its front-end renderer in live_renderer "
                f"(lower-case letters, digits and -), got {renderer!r}"
            )
        live = metadata.get("live") or {}
        if not isinstance(live, dict):
            raise DomainError(f"{where}: live must be a JSON object")
        names = live.get("parameter_names")
        if names is not None and (
            not isinstance(names, list) or not all(isinstance(n, str) for n in names)
        ):
            raise DomainError(f"{where}: live.parameter_names must be a list of strings")
        options = live.get("options")
        if options is not None and not isinstance(options, dict):
            raise DomainError(f"{where}: live.options must be a JSON object")


def media_file_name(metadata: dict[str, Any], trajectory_id: int) -> str:
    """The file name of item ``trajectory_id`` in a domain's media folder."""
    pattern = str(metadata["media"]["file_pattern"])
    return pattern.format(id=int(trajectory_id))
