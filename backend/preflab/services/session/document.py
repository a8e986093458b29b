"""The session document: everything the participant's client shows at the current step.

Built as the API's own model (``SessionDocument``), so the fields sent are the
fields the schema declares; fields of other steps are null.
"""

from __future__ import annotations

import numpy as np

from preflab.api.schemas.participant import (
    BlockInfo,
    BlockRankingOut,
    BlockRankingTrial,
    CandidateOut,
    Completion,
    ConsentPage,
    FavoriteOut,
    PageText,
    Progress,
    QueryOut,
    QuestionnaireItem,
    QuestionnaireOut,
    Scale,
    ScaleLabel,
    SessionDocument,
    StudyInfo,
    TrialInfo,
)
from preflab.db.models import Trial
from preflab.enums import CompletionStatus, Step, TrialStatus
from preflab.protocols import Protocol
from preflab.protocols.schema import Item
from preflab.services.context import ServerContext
from preflab.services.session.snapshot import Snapshot


def build_document(ctx: ServerContext, snap: Snapshot) -> SessionDocument:
    p, protocol = snap.participant, snap.protocol
    doc = SessionDocument(
        step=Step(p.step),
        study=StudyInfo(title=protocol.title),
        consent=None,
        instructions=None,
        block=None,
        trial=None,
        query=None,
        favorite=None,
        questionnaire=None,
        block_ranking=None,
        completion=None,
        progress=_progress(snap),
    )
    if p.step == Step.consent:
        c = protocol.consent
        doc.consent = ConsentPage(
            title=c.title, text=c.text, button_label=c.button_label, decline_label=c.decline_label
        )
    elif p.step == Step.instructions:
        i = protocol.instructions
        doc.instructions = PageText(title=i.title, text=i.text, button_label=i.button_label)
    elif p.step == Step.done:
        doc.completion = completion(protocol, declined=p.consent_declined_at is not None)
    else:
        trial = snap.current_trial()
        block = protocol.block(trial.block_name)
        doc.block = BlockInfo(
            index=trial.block_position,
            name=block.name,
            title=block.title,
            description=block.description,
            n_blocks=len(protocol.blocks),
            n_trials=block.n_trials,
        )
        if p.step in (Step.ranking, Step.questionnaire):
            doc.trial = _trial_info(protocol, trial)
        if p.step == Step.ranking:
            _add_query(ctx, snap, trial, doc)
        elif p.step == Step.questionnaire:
            doc.questionnaire = _questionnaire(protocol, trial)
        elif p.step == Step.block_ranking:
            br = protocol.block_ranking
            doc.block_ranking = BlockRankingOut(
                title=br.title,
                prompt=br.prompt,
                trials=[
                    BlockRankingTrial(id=t.id, label=t.label)
                    for t in snap.block_trials(trial.block_position)
                ],
            )
    return doc


def _progress(snap: Snapshot) -> Progress:
    questionnaire = snap.protocol.questionnaire
    return Progress(
        trials_completed=sum(
            1
            for t in snap.trials
            if t.status == TrialStatus.finished and (t.questionnaire_done_at or not questionnaire)
        ),
        n_trials=len(snap.trials),
    )


def _trial_info(protocol: Protocol, trial: Trial) -> TrialInfo:
    block = protocol.block(trial.block_name)
    prompt = next((v.prompt for v in block.variants if v.name == trial.variant), "")
    return TrialInfo(
        id=trial.id,
        index=trial.trial_index,
        label=trial.label,
        variant=trial.variant,
        prompt=prompt,
        domain=trial.domain,
        iteration=trial.iterations,
        min_iterations=protocol.trials.min_iterations,
        max_iterations=protocol.trials.max_iterations,
        can_finish=trial.status == TrialStatus.active
        and trial.iterations >= protocol.trials.min_iterations,
        can_view_predicted_best=predicted_best_available(trial),
    )


def predicted_best_available(trial: Trial) -> bool:
    """From the first ranking on: under the prior alone, the belief mean is about zero and its
    argmax an arbitrary item, which would show the participant a meaningless "best"."""
    return trial.iterations >= 1


def _add_query(ctx: ServerContext, snap: Snapshot, trial: Trial, doc: SessionDocument) -> None:
    domain = ctx.domain_of(snap.study, trial.domain)
    assert snap.query is not None
    doc.query = QueryOut(
        id=snap.query.id,
        candidates=[
            CandidateOut(
                id=c.id,
                trajectory_id=c.trajectory_id,
                clip_url=ctx.clip_url(
                    domain, trial.variant, c.trajectory_id, token=snap.participant.token
                ),
            )
            for c in snap.candidates
        ],
    )
    if trial.favorite_trajectory_id is not None:
        doc.favorite = FavoriteOut(
            candidate_id=trial.favorite_candidate_id,
            trajectory_id=trial.favorite_trajectory_id,
            clip_url=ctx.clip_url(
                domain, trial.variant, trial.favorite_trajectory_id, token=snap.participant.token
            ),
        )


def _questionnaire(protocol: Protocol, trial: Trial) -> QuestionnaireOut:
    q = protocol.questionnaire
    assert q is not None
    return QuestionnaireOut(
        trial_id=trial.id,
        title=q.title,
        prompt=q.prompt,
        items=[
            QuestionnaireItem(id=item.id, text=item.text, construct=item.construct_name)
            for item in questionnaire_items(protocol, trial)
        ],
        scale=Scale(
            min=q.scale.min,
            max=q.scale.max,
            labels=[ScaleLabel(value=lab.value, label=lab.label) for lab in q.scale.labels],
        ),
    )


def questionnaire_items(protocol: Protocol, trial: Trial) -> list[Item]:
    """The trial's questionnaire items in the order shown (per-trial shuffle if asked)."""
    q = protocol.questionnaire
    assert q is not None
    items = list(q.items)
    if q.shuffle_items:
        order = np.random.default_rng([trial.seed, 1]).permutation(len(items))
        items = [items[int(i)] for i in order]
    return items


def completion(protocol: Protocol, *, declined: bool) -> Completion:
    if declined:
        return Completion(
            status=CompletionStatus.declined,
            message="You chose not to take part. Thank you for your time; you can close this page.",
            code=None,
            redirect_url=None,
        )
    c = protocol.completion
    redirect = c.redirect_url.replace("{code}", c.code or "") if c.redirect_url else None
    return Completion(
        status=CompletionStatus.completed, message=c.message, code=c.code, redirect_url=redirect
    )
