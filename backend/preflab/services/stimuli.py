"""What a participant is shown for one item of a domain: its media link or live parameters.

The presentation of a stimulus in the participant API (``StimulusOut``, and the
``clip_url`` of the session document), built from the server's resources: the
context says whether this server renders clips and how long a signed link lasts.
"""

from __future__ import annotations

import time
from typing import NamedTuple

from preflab.domains import Domain
from preflab.enums import StimulusKind
from preflab.schemas.participant import StimulusOut
from preflab.services.clips import signed_clip_url
from preflab.services.context import ServerContext


def media_url(
    ctx: ServerContext, domain: Domain, variant: str, trajectory_id: int, *, token: str
) -> str | None:
    """The item's media link for the participant with ``token`` (signed: see services.clips).

    None when the domain has no media, or its clips are rendered and this
    server has no clip renderer.
    """
    extension = domain.media_extension
    if extension is None or not (domain.has_media_files or ctx.clips is not None):
        return None
    return signed_clip_url(
        domain.name,
        variant,
        trajectory_id,
        token=token,
        now=time.time(),
        ttl_s=ctx.settings.clip_link_ttl_s,
        extension=extension,
    )


class Shown(NamedTuple):
    """One item as the session document shows it: the video clip link (``clip_url``, kept
    for clients that read only that) and the stimulus, both from one signed link."""

    clip_url: str | None
    stimulus: StimulusOut | None


def shown(
    ctx: ServerContext, domain: Domain, variant: str, trajectory_id: int, *, token: str
) -> Shown:
    """What the participant with ``token`` is shown for one item (None parts: no stimuli)."""
    kind = domain.stimulus_kind
    if kind is None:
        return Shown(None, None)
    if kind == StimulusKind.live:
        live = StimulusOut(
            kind=kind,
            url=None,
            mime_type=None,
            renderer=domain.live_renderer,
            parameters=domain.live_parameters(trajectory_id),
            parameter_names=domain.live_parameter_names,
            renderer_options=domain.live_options,
        )
        return Shown(None, live)
    # Signed once: the clip link and the stimulus's link are the same link.
    url = media_url(ctx, domain, variant, trajectory_id, token=token)
    if url is None:
        return Shown(None, None)  # rendered clips, and no renderer on this server
    media = StimulusOut(
        kind=kind,
        url=url,
        mime_type=domain.mime_type,
        renderer=None,
        parameters=None,
        parameter_names=None,
        renderer_options=None,
    )
    return Shown(url if kind == StimulusKind.video else None, media)
