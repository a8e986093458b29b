"""Clips rendered before they are asked for: the first query of the trial a participant is
about to start.

A trial's first query depends only on its algorithm, seed and domain (a fresh
optimizer asks it), so it is known before the trial starts. While the
participant reads the consent and the instructions (or answers a trial's
questionnaire before the next one), the server computes that query exactly as
``engine.TrialStart`` will and queues its clips at ``live`` priority, so
they are rendered (and the browser can fetch them) by the time the ranking
screen opens. Nothing is stored: the trial start computes the query again,
and the forecast only decides which clips are warm.

The forecast runs on the context's background thread, never in the request,
and once per trial and process.
"""

from __future__ import annotations

import logging

from preflab.db.models import Trial
from preflab.enums import Step, TrialStatus
from preflab.services.context import ServerContext
from preflab.services.optimizer import TrialOptimizer
from preflab.services.session.snapshot import Snapshot

log = logging.getLogger(__name__)

# Steps from which the next thing the participant does is start trial 0.
BEFORE_TRIALS = frozenset(
    {Step.device_check, Step.consent, Step.survey, Step.instructions, Step.comprehension}
)
# Steps after a trial's rankings, from which the next trial (if any) starts.
BETWEEN_TRIALS = frozenset({Step.questionnaire, Step.block_ranking})


def upcoming_trial(snap: Snapshot) -> Trial | None:
    """The trial the participant will start next, if they are not inside one now."""
    if snap.expired or snap.archived or not snap.trials:
        return None
    step = snap.step
    position: int | None = None
    if step in BEFORE_TRIALS and snap.participant.outcome is None:
        # A survey after the trials comes when every trial is over.
        position = 0 if snap.trials[0].status == TrialStatus.pending else None
    elif step in BETWEEN_TRIALS:
        position = snap.participant.trial_position + 1
    if position is None or position >= len(snap.trials):
        return None
    trial = snap.trials[position]
    return trial if trial.status == TrialStatus.pending else None


def warm_first_query(ctx: ServerContext, snap: Snapshot) -> None:
    """Queue the clips of the next trial's first query (on the background thread)."""
    trial = upcoming_trial(snap)
    if trial is None or ctx.clips is None or not ctx.first_query_unseen(trial.id):
        return
    try:
        domain = ctx.domain_of(snap.study, trial.domain)
    except Exception:  # a missing or changed domain is reported when the trial starts
        return
    if not domain.has_clips:
        return
    protocol = snap.protocol
    algorithm, seed, variant = trial.algorithm, trial.seed, trial.variant

    def forecast() -> None:
        # As TrialStart.compute: a fresh optimizer from the seed, its estimate, then its ask.
        opt = TrialOptimizer.fresh(
            algorithm=algorithm, dim=domain.dim, settings=protocol.optimizer, seed=seed
        )
        opt.estimate(domain.features)
        _, items = opt.ask(domain.features)
        ctx.prefetch(domain, variant, items)

    ctx.in_background(forecast, f"the first query of trial {trial.id}")
