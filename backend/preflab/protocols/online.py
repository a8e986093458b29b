"""Protocol sections for studies run online (on Prolific or another panel) and their checks.

- ``entry``: the public study link's query parameters and which one identifies a person;
- ``assignment``: when a participant stops counting for balance, and caps;
- ``outcomes``: the code and redirect for each way a session can end;
- ``device_check``: what the participant's browser and screen must offer;
- ``comprehension``: multiple-choice questions about the instructions, with a retry limit;
- ``survey``: demographics and free-text items (single / multiple choice, number, text);
- ``viewing``: whether every clip must be watched to the end before a ranking;
- ``quality``: the thresholds of the data-quality flags.

Attention checks are questionnaire items with ``attention_check`` (see ``schema.Item``).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from preflab.text import FREE_TEXT, hidden_characters

# A query-parameter name as panels use them (PROLIFIC_PID, workerId, id, ...).
ParamName = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_.-]{0,63}$")]
Text = Annotated[str, Field(min_length=1)]
ItemId = Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9_.-]*$", max_length=64)]


# The validation context of a protocol read back from a study (schema.Protocol.from_study).
STORED_PROTOCOL = "stored_protocol"
# Fields whose text is copied, not read (a panel's completion code, a link): no invisible
# character at all, not even the marks of right-to-left writing.
_VERBATIM_FIELDS = frozenset({"code", "redirect_url"})


def _hidden_in(value: Any, *, allow: frozenset[str]) -> str | None:
    """What is hidden in a field's value (a string, or strings in lists and mappings)."""
    if isinstance(value, str):
        return hidden_characters(value, allow=allow)
    if isinstance(value, list | tuple):
        for index, item in enumerate(value):
            problem = _hidden_in(item, allow=allow)
            if problem:
                return f"item {index} {problem}"
    if isinstance(value, dict):
        for key, item in value.items():
            problem = _hidden_in(key, allow=allow) or _hidden_in(item, allow=allow)
            if problem:
                return f"{key!r}: {problem}"
    return None  # numbers, and nested sections, which check their own fields


def shown_text(cls: type[BaseModel], value: Any, info: ValidationInfo) -> Any:
    """Every text of a protocol reaches participants or the exports: refuse the characters
    that hide text or change its direction (the rule is preflab.text's, for free text).

    One validator of every field of every section, so a field added later is checked too.
    A protocol stored with a study is not checked again: the study was accepted by the
    rules of its day, and must keep running.
    """
    if info.context and info.context.get(STORED_PROTOCOL):
        return value
    allow = frozenset() if info.field_name in _VERBATIM_FIELDS else FREE_TEXT
    problem = _hidden_in(value, allow=allow)
    if problem:
        raise ValueError(problem)
    return value


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    _shown_text = field_validator("*")(classmethod(shown_text))


def _http_url(value: str | None) -> str | None:
    if value is not None and not value.startswith(("https://", "http://")):
        raise ValueError("must start with https:// or http://")
    return value


class Entry(_Model):
    """How people arrive through the public study link ``/join/<study_key>``."""

    parameters: list[ParamName] = Field(
        default_factory=lambda: ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"],
        max_length=20,
        description="query parameters captured and stored with the participant",
    )
    external_id: ParamName | None = Field(
        default="PROLIFIC_PID",
        description="the parameter that identifies a person: the same value coming back "
        "resumes the same participant (null: a browser cookie is the only way back)",
    )
    attempt_id: ParamName | None = Field(
        default="SESSION_ID",
        description="the parameter naming the panel's attempt (Prolific's SESSION_ID): a "
        "returning external id from another browser resumes only with an attempt id already "
        "on record (null, or a parameter not listed: only the same browser resumes)",
    )
    require_external_id: bool = Field(
        default=False, description="refuse a visit without the external id parameter"
    )

    @model_validator(mode="before")
    @classmethod
    def _default_attempt(cls, data: Any) -> Any:
        # The default names Prolific's parameter; a panel whose link lacks it has none.
        if isinstance(data, dict) and "attempt_id" not in data and "parameters" in data:
            parameters = data["parameters"]
            if isinstance(parameters, list) and "SESSION_ID" not in parameters:
                return {**data, "attempt_id": None}
        return data

    @model_validator(mode="after")
    def _listed(self) -> Entry:
        if self.external_id is not None and self.external_id not in self.parameters:
            raise ValueError(
                f"external_id {self.external_id!r} must be one of the parameters {self.parameters}"
            )
        if self.attempt_id is not None and self.attempt_id not in self.parameters:
            raise ValueError(
                f"attempt_id {self.attempt_id!r} must be one of the parameters {self.parameters}"
            )
        if self.attempt_id is not None and self.attempt_id == self.external_id:
            raise ValueError("attempt_id must be another parameter than external_id")
        if len(set(self.parameters)) != len(self.parameters):
            raise ValueError("parameters: each name may appear once")
        return self


class Assignment(_Model):
    """Which participants hold a place in the balance of conditions, and caps."""

    activity_timeout_minutes: float = Field(
        default=30.0,
        gt=0,
        le=7 * 24 * 60,
        description="a participant who arrived through the public link and has done nothing "
        "for this long stops counting for balance (timed out)",
    )
    unstarted_timeout_minutes: float = Field(
        default=10.0,
        gt=0,
        le=7 * 24 * 60,
        description="a participant from the public link who has done nothing at all since "
        "arriving holds a place only this long (so visits that never start, or a flood of "
        "them, do not fill the study)",
    )
    resume_after_timeout: bool = Field(
        default=True,
        description="a timed-out participant who comes back continues (and counts again); "
        "false: they see the timed-out page",
    )
    per_condition_cap: int | None = Field(
        default=None, ge=1, description="completed or active participants per condition order"
    )
    total_cap: int | None = Field(
        default=None, ge=1, description="completed or active participants in the study"
    )


class OutcomePage(_Model):
    """What a participant sees when their session ends this way."""

    message: Text | None = None
    code: Annotated[str, Field(min_length=1, max_length=64)] | None = Field(
        default=None, description="the panel's code for this outcome (e.g. Prolific's)"
    )
    redirect_url: str | None = Field(
        default=None, description="where to send the participant; '{code}' is replaced"
    )

    @field_validator("redirect_url")
    @classmethod
    def _http(cls, value: str | None) -> str | None:
        return _http_url(value)


class Outcomes(_Model):
    """Per way a session can end: message, code and redirect (``completed`` falls back to the
    protocol's ``completion``)."""

    completed: OutcomePage | None = None
    declined: OutcomePage = OutcomePage()
    screened_out: OutcomePage = OutcomePage()
    timed_out: OutcomePage = OutcomePage()
    no_places: OutcomePage = OutcomePage()
    # A visit with the panel id of a participant who started in another browser.
    started_elsewhere: OutcomePage = OutcomePage()


Pointer = Literal["mouse", "touch"]


def _any_pointer() -> list[Pointer]:
    return ["mouse", "touch"]


class DeviceCheck(_Model):
    """Checked in the participant's browser before consent; a failing device is screened out."""

    min_width: int = Field(default=0, ge=0, le=10_000, description="viewport width, CSS px")
    min_height: int = Field(default=0, ge=0, le=10_000, description="viewport height, CSS px")
    pointer: list[Pointer] = Field(
        default_factory=_any_pointer,
        min_length=1,
        description="input devices allowed: mouse (a fine pointer) and/or touch",
    )
    test_clip: bool = Field(
        default=True,
        description="play a real H.264 test clip (the format of the study's clips) before consent",
    )


class ChoiceQuestion(_Model):
    id: ItemId
    text: Text
    options: list[Text] = Field(min_length=2, max_length=12)
    correct: Text

    @model_validator(mode="after")
    def _correct_is_an_option(self) -> ChoiceQuestion:
        if self.correct not in self.options:
            raise ValueError(f"correct answer {self.correct!r} is not one of the options")
        if len(set(self.options)) != len(self.options):
            raise ValueError("options must be distinct")
        return self


class Comprehension(_Model):
    """Questions about the instructions, asked after them; failing every attempt screens out."""

    title: Text = "Check your understanding"
    prompt: str = "Answer these questions about the instructions."
    questions: list[ChoiceQuestion] = Field(min_length=1, max_length=20)
    max_attempts: int = Field(default=2, ge=1, le=10)

    @model_validator(mode="after")
    def _unique(self) -> Comprehension:
        ids = [q.id for q in self.questions]
        if len(set(ids)) != len(ids):
            raise ValueError("questions: ids must be distinct")
        return self


SurveyKind = Literal["single", "multiple", "number", "text"]
MAX_TEXT_LENGTH = 5000


class SurveyItem(_Model):
    id: ItemId
    kind: SurveyKind
    text: Text
    options: list[Text] = Field(default_factory=list, max_length=50)
    min: float | None = Field(default=None, description="number items: lowest accepted value")
    max: float | None = Field(default=None, description="number items: highest accepted value")
    integer: bool = Field(default=True, description="number items: whole numbers only")
    max_length: int = Field(
        default=500, ge=1, le=MAX_TEXT_LENGTH, description="text items: most characters"
    )
    required: bool = True
    prefer_not_to_say: bool = Field(
        default=True, description="offer 'Prefer not to say' (an answer of its own)"
    )

    @model_validator(mode="after")
    def _fits_kind(self) -> SurveyItem:
        if self.kind in ("single", "multiple"):
            if len(self.options) < 2:
                raise ValueError(f"a {self.kind}-choice item needs at least 2 options")
            if len(set(self.options)) != len(self.options):
                raise ValueError("options must be distinct")
        elif self.options:
            raise ValueError(f"options belong to choice items, not {self.kind} items")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min}) exceeds max ({self.max})")
        return self


class Survey(_Model):
    """Demographics and other questions, asked once, before or after the trials."""

    title: Text = "About you"
    prompt: str = ""
    when: Literal["before_trials", "after_trials"] = "after_trials"
    items: list[SurveyItem] = Field(min_length=1, max_length=100)

    @model_validator(mode="after")
    def _unique(self) -> Survey:
        ids = [i.id for i in self.items]
        if len(set(ids)) != len(ids):
            raise ValueError("items: ids must be distinct")
        return self


class Viewing(_Model):
    require_full_view: bool = Field(
        default=False,
        description="Submit stays disabled until every candidate of the query has been "
        "watched to the end once (the favorite and the predicted best do not count)",
    )
    min_watched_fraction: float = Field(
        default=0.9,
        ge=0.0,
        le=1.0,
        description="watched to the end means: the clip ended with at least this share of it "
        "played (skipping to the end does not count); also the quality flag's rule",
    )


class Quality(_Model):
    """Thresholds of the data-quality flags computed from what is stored."""

    min_ranking_seconds: float = Field(
        default=3.0,
        ge=0,
        le=3600,
        description="a ranking submitted sooner after its query was shown is flagged fast",
    )
    idle_gap_minutes: float = Field(
        default=10.0,
        gt=0,
        le=24 * 60,
        description="a pause this long between two actions is flagged as an idle gap",
    )
