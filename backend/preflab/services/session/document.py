"""The session document: everything the participant's client shows at the current step.

Built as the API's own model (``SessionDocument``), so the fields sent are the
fields the schema declares; fields of other steps are null.
"""

from __future__ import annotations

import numpy as np

from preflab.db.models import Candidate, Participant, Trial
from preflab.domains import Domain
from preflab.enums import Outcome, Step, TrialStatus
from preflab.protocols import Protocol
from preflab.protocols.schema import Item
from preflab.schemas.participant import (
    CLIP_TYPE,
    DEVICE_TEST_CLIP,
    BlockInfo,
    BlockRankingOut,
    BlockRankingTrial,
    CandidateOut,
    ChoiceQuestionOut,
    Completion,
    ComprehensionOut,
    ConsentPage,
    DeviceCheckOut,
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
    SurveyItemOut,
    SurveyOut,
    TrialInfo,
)
from preflab.services import stimuli
from preflab.services.context import ServerContext
from preflab.services.session.snapshot import Snapshot
from preflab.services.session.warm import prefetch_urls


def build_document(ctx: ServerContext, snap: Snapshot) -> SessionDocument:
    p, protocol = snap.participant, snap.protocol
    step = snap.step
    doc = SessionDocument(
        step=Step(step),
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
        device_check=None,
        comprehension=None,
        survey=None,
        progress=_progress(snap),
    )
    if step == Step.device_check:
        doc.device_check = _device_check(protocol, snap)
    elif step == Step.comprehension:
        doc.comprehension = _comprehension(protocol, snap)
    elif step == Step.survey:
        doc.survey = _survey(protocol)
    elif step == Step.consent:
        c = protocol.consent
        doc.consent = ConsentPage(
            title=c.title, text=c.text, button_label=c.button_label, decline_label=c.decline_label
        )
    elif step == Step.instructions:
        i = protocol.instructions
        doc.instructions = PageText(title=i.title, text=i.text, button_label=i.button_label)
    elif step == Step.done:
        doc.completion = completion(
            protocol, snap.outcome or _legacy_outcome(p), reason=p.outcome_reason
        )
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
        if step in (Step.ranking, Step.questionnaire):
            doc.trial = _trial_info(protocol, trial)
        if step == Step.ranking:
            _add_query(ctx, snap, trial, doc)
        elif step == Step.questionnaire:
            doc.questionnaire = _questionnaire(protocol, trial)
        elif step == Step.block_ranking:
            br = protocol.block_ranking
            doc.block_ranking = BlockRankingOut(
                title=br.title,
                prompt=br.prompt,
                trials=[
                    _block_ranking_trial(ctx, snap, protocol, t)
                    for t in snap.block_trials(trial.block_position)
                ],
            )
    doc.prefetch_urls = prefetch_urls(ctx, snap)
    return doc


def _device_check(protocol: Protocol, snap: Snapshot) -> DeviceCheckOut:
    check = protocol.device_check
    assert check is not None
    last = snap.last_device_check
    return DeviceCheckOut(
        min_width=check.min_width,
        min_height=check.min_height,
        pointer=list(check.pointer),
        test_clip_url=DEVICE_TEST_CLIP if check.test_clip else None,
        clip_type=CLIP_TYPE,
        problems=list(last.reasons) if last is not None and not last.passed else [],
    )


def _comprehension(protocol: Protocol, snap: Snapshot) -> ComprehensionOut:
    c = protocol.comprehension
    assert c is not None
    i = protocol.instructions
    attempts = snap.comprehension_attempts
    last = attempts[-1] if attempts else None
    return ComprehensionOut(
        title=c.title,
        prompt=c.prompt,
        instructions=PageText(title=i.title, text=i.text, button_label=i.button_label),
        questions=[
            ChoiceQuestionOut(id=q.id, text=q.text, options=list(q.options)) for q in c.questions
        ],
        attempt=len(attempts) + 1,
        max_attempts=c.max_attempts,
        wrong=list(last.wrong) if last is not None and not last.passed else [],
    )


def _survey(protocol: Protocol) -> SurveyOut:
    survey = protocol.survey
    assert survey is not None
    return SurveyOut(
        title=survey.title,
        prompt=survey.prompt,
        items=[
            SurveyItemOut(
                id=item.id,
                kind=item.kind,
                text=item.text,
                options=list(item.options),
                min=item.min,
                max=item.max,
                integer=item.integer,
                max_length=item.max_length,
                required=item.required,
                prefer_not_to_say=item.prefer_not_to_say,
            )
            for item in survey.items
        ],
    )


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


def _block_ranking_trial(
    ctx: ServerContext, snap: Snapshot, protocol: Protocol, trial: Trial
) -> BlockRankingTrial:
    """A trial of the block ranking with its reminders: its variant, its prompt and the favorite
    the participant kept in it."""
    block = protocol.block(trial.block_name)
    prompt = next((v.prompt for v in block.variants if v.name == trial.variant), "")
    favorite = None
    if trial.favorite_trajectory_id is not None:
        domain = ctx.domain_of(snap.study, trial.domain)
        media = stimuli.shown(
            ctx, domain, trial.variant, trial.favorite_trajectory_id, token=snap.participant.token
        )
        favorite = FavoriteOut(
            candidate_id=None,
            trajectory_id=trial.favorite_trajectory_id,
            clip_url=media.clip_url,
            stimulus=media.stimulus,
        )
    return BlockRankingTrial(
        id=trial.id,
        label=trial.label,
        variant=trial.variant,
        prompt=prompt,
        rankings=trial.iterations,
        favorite=favorite,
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
        require_full_view=snap.protocol.viewing.require_full_view,
        min_watched_fraction=snap.protocol.viewing.min_watched_fraction,
        candidates=[_candidate(ctx, snap, domain, trial, c) for c in snap.candidates],
    )
    if trial.favorite_trajectory_id is not None:
        media = stimuli.shown(
            ctx, domain, trial.variant, trial.favorite_trajectory_id, token=snap.participant.token
        )
        doc.favorite = FavoriteOut(
            candidate_id=trial.favorite_candidate_id,
            trajectory_id=trial.favorite_trajectory_id,
            clip_url=media.clip_url,
            stimulus=media.stimulus,
        )


def _candidate(
    ctx: ServerContext, snap: Snapshot, domain: Domain, trial: Trial, c: Candidate
) -> CandidateOut:
    media = stimuli.shown(ctx, domain, trial.variant, c.trajectory_id, token=snap.participant.token)
    return CandidateOut(
        id=c.id, trajectory_id=c.trajectory_id, clip_url=media.clip_url, stimulus=media.stimulus
    )


def _questionnaire(protocol: Protocol, trial: Trial) -> QuestionnaireOut:
    q = protocol.questionnaire
    assert q is not None
    return QuestionnaireOut(
        trial_id=trial.id,
        title=q.title,
        prompt=q.prompt,
        items=[
            QuestionnaireItem(
                id=item.id,
                text=item.text,
                construct=item.construct_name,
                attention_check=item.attention_check is not None,
            )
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


# What each way of ending says when the protocol gives no message of its own.
DEFAULT_MESSAGES = {
    Outcome.completed: "Thank you for taking part.",
    Outcome.declined: "You chose not to take part. Thank you for your time; you can close "
    "this page.",
    Outcome.screened_out: "Thank you for your interest. This study cannot go on in this session.",
    Outcome.timed_out: "This session has ended because nothing happened in it for too long. "
    "Thank you for your time.",
}


def _legacy_outcome(p: Participant) -> Outcome:
    # Sessions that ended before outcomes were stored (migration 0007 fills them in).
    return Outcome.declined if p.consent_declined_at is not None else Outcome.completed


def completion(protocol: Protocol, outcome: str, *, reason: str | None = None) -> Completion:
    """The end page of a session that ended with ``outcome``: message, code and redirect."""
    kind = Outcome(outcome)
    page = protocol.completion_page(kind)
    redirect = page.redirect_url.replace("{code}", page.code or "") if page.redirect_url else None
    message = page.message or DEFAULT_MESSAGES[kind]
    if reason and kind == Outcome.screened_out:
        message = f"{message} ({reason[0].upper()}{reason[1:]}.)"
    return Completion(status=kind, message=message, code=page.code, redirect_url=redirect)
