"""Clips rendered before they are asked for: the first query of the trial a participant is
about to start.

A trial's first query depends only on its algorithm, seed and domain (a fresh
optimizer asks it), so it is known before the trial starts. While the
participant reads the consent and the instructions (or answers a trial's
questionnaire before the next one), the server computes that query exactly as
``trial_start.TrialStart`` will and queues its clips at ``live`` priority
(``background`` while the current trial's own queries may still come), so
they are rendered (and the browser can fetch them) by the time the ranking
screen opens. Nothing is stored: the trial start computes the query again,
and the forecast only decides which clips are warm.

The forecast runs on the context's background thread, never in the request,
and once per trial and process. Once it is known, the session document lists
the clips' links (``prefetch_urls``) so the browser fetches them ahead too:
on the consent and instructions pages, at a questionnaire, and on the
ranking screen of a trial the participant may finish.
"""

from __future__ import annotations

import logging

from preflab.db.models import Trial
from preflab.enums import Step, TrialStatus
from preflab.services.clips import RenderPriority
from preflab.services.context import ServerContext
from preflab.services.optimizer import TrialOptimizer
from preflab.services.session.snapshot import Snapshot
from preflab.services.stimuli import media_url

log = logging.getLogger(__name__)

# Steps from which the next thing the participant does is start trial 0.
BEFORE_TRIALS = frozenset(
    {Step.device_check, Step.consent, Step.survey, Step.instructions, Step.comprehension}
)
# Steps after a trial's rankings, from which the next trial (if any) starts.
BETWEEN_TRIALS = frozenset({Step.questionnaire, Step.block_ranking})


def upcoming_trial(snap: Snapshot) -> Trial | None:
    """The trial the participant will start next: before the trials, between two, or on the
    ranking screen once the current trial may end with the next submit or finish."""
    if snap.expired or snap.archived or not snap.trials:
        return None
    step = snap.step
    position: int | None = None
    if step in BEFORE_TRIALS and snap.participant.outcome is None:
        # A survey after the trials comes when every trial is over.
        position = 0 if snap.trials[0].status == TrialStatus.pending else None
    elif step in BETWEEN_TRIALS:
        position = snap.participant.trial_position + 1
    elif step == Step.ranking:
        current = snap.trials[snap.participant.trial_position]
        if current.iterations + 1 >= snap.protocol.trials.min_iterations:
            position = snap.participant.trial_position + 1
    if position is None or position >= len(snap.trials):
        return None
    trial = snap.trials[position]
    return trial if trial.status == TrialStatus.pending else None


def warm_first_query(ctx: ServerContext, snap: Snapshot) -> None:
    """Queue the clips of the next trial's first query (forecast on the background thread)."""
    trial = upcoming_trial(snap)
    if trial is None:
        return
    try:
        domain = ctx.domain_of(snap.study, trial.domain)
    except Exception:  # a missing or changed domain is reported when the trial starts
        return
    # Rendered clips are rendered ahead; media files copied in (images, recordings) are
    # only fetched ahead by the browser (prefetch_urls); live items need neither.
    rendered = ctx.clips is not None and domain.has_clips and not domain.has_media_files
    if not (rendered or domain.has_media_files):
        return
    # From the ranking screen, the current trial's next queries come first.
    priority = RenderPriority.background if snap.step == Step.ranking else RenderPriority.live
    compute, requeue = ctx.prerender.claim_forecast(trial.id, priority)
    if requeue is not None:
        ctx.prerender.prefetch(domain, trial.variant, requeue, priority)
    if not compute:
        return
    protocol = snap.protocol
    trial_id, algorithm, seed, variant = trial.id, trial.algorithm, trial.seed, trial.variant

    def forecast() -> None:
        # As TrialStart.compute: a fresh optimizer from the seed, its estimate, then its ask.
        opt = TrialOptimizer.fresh(
            algorithm=algorithm, dim=domain.dim, settings=protocol.optimizer, seed=seed
        )
        opt.estimate(domain.features)
        _, items = opt.ask(domain.features)
        ctx.prerender.store_forecast(trial_id, domain, variant, items)

    ctx.prerender.in_background(forecast, f"the first query of trial {trial.id}")


def prefetch_urls(ctx: ServerContext, snap: Snapshot) -> list[str]:
    """The media links of the next trial's first query, once forecast (else empty)."""
    trial = upcoming_trial(snap)
    if trial is None:
        return []
    items = ctx.prerender.forecast(trial.id)
    if not items:
        return []
    try:
        domain = ctx.domain_of(snap.study, trial.domain)
    except Exception:
        return []
    urls = [
        media_url(ctx, domain, trial.variant, item, token=snap.participant.token) for item in items
    ]
    return [url for url in urls if url is not None]
