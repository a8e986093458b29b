"""What a participant is shown for one item of a domain: its media link or live parameters.

The presentation of a stimulus in the participant API (``StimulusOut``, and the
``clip_url`` of the session document), built from the server's resources: the
context says whether this server renders clips and how long a signed link lasts.
"""

from __future__ import annotations

import time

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


def clip_url(
    ctx: ServerContext, domain: Domain, variant: str, trajectory_id: int, *, token: str
) -> str | None:
    """The item's video clip link (the ``clip_url`` of the session document), else None."""
    if domain.stimulus_kind != StimulusKind.video:
        return None
    return media_url(ctx, domain, variant, trajectory_id, token=token)


def stimulus(
    ctx: ServerContext, domain: Domain, variant: str, trajectory_id: int, *, token: str
) -> StimulusOut | None:
    """What the participant with ``token`` is shown for one item; None without stimuli."""
    kind = domain.stimulus_kind
    if kind is None:
        return None
    if kind == StimulusKind.live:
        return StimulusOut(
            kind=kind,
            url=None,
            mime_type=None,
            renderer=domain.live_renderer,
            parameters=domain.live_parameters(trajectory_id),
            parameter_names=domain.live_parameter_names,
            renderer_options=domain.live_options,
        )
    url = media_url(ctx, domain, variant, trajectory_id, token=token)
    if url is None:
        return None  # rendered clips, and no renderer on this server
    return StimulusOut(
        kind=kind,
        url=url,
        mime_type=domain.mime_type,
        renderer=None,
        parameters=None,
        parameter_names=None,
        renderer_options=None,
    )
