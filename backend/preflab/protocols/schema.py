"""The schema of a study protocol file (``study_protocols/*.yaml``).

A protocol is everything a study needs besides its data: the pages a
participant reads, the blocks of trials (which domain, which algorithms, which
task variants), the optimizer's settings, the questionnaire and the end-of-block
ranking. Unknown keys are errors, so a typo cannot silently fall back to a
default.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    create_model,
    field_validator,
    model_validator,
)

from preflab.algorithms.options import Option
from preflab.algorithms.registry import GENERATORS, algorithm_names, protocol_options
from preflab.enums import Correction, Outcome, ZeroMethod
from preflab.protocols.online import (
    STORED_PROTOCOL,
    Assignment,
    Comprehension,
    DeviceCheck,
    Entry,
    OutcomePage,
    Outcomes,
    Quality,
    Survey,
    Viewing,
    shown_text,
)


def _registered_algorithm(name: str) -> str:
    # Checked against the registry when a protocol is validated (not frozen at
    # import), so a generator registered later is accepted like a built-in one.
    names = [repr(n) for n in algorithm_names()]
    if name not in algorithm_names():
        import difflib

        choices = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
        close = difflib.get_close_matches(name, algorithm_names(), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown algorithm {name!r}{hint} (it should be {choices})")
    return name


Algorithm = Annotated[
    str,
    AfterValidator(_registered_algorithm),
    Field(description="a registered query generator, e.g. " + ", ".join(algorithm_names())),
]
Slug = Annotated[
    str,
    Field(
        pattern=r"^[a-z0-9][a-z0-9_.-]*$",
        max_length=64,
        description="lower-case letters, digits, '-', '_', '.'",
    ),
]
Text = Annotated[str, Field(min_length=1)]
# The construct of attention-check items: no scale of the study's.
ATTENTION_CONSTRUCT = "attention_check"


# Ceilings that keep one ranking's optimizer step near a second of one core:
# measured on the 2-core machine (synthetic-d8, one ranking then the next
# query), 10,000 particles take 0.14-0.42 s by algorithm, 50,000 about 1 s,
# 200,000 4-5 s; n_samples = 10,000 adds up to 1 s to CMA-ES-IG. Every ranking
# of a study pays it, in a server thread, so larger values are refused.
MAX_PARTICLES = 50_000
MAX_ITERATIONS = 200


class _Model(BaseModel):
    # Every number must be finite: a protocol with `.inf` or `.nan` would be
    # accepted and then fail for every participant at the first trial.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    _shown_text = field_validator("*")(classmethod(shown_text))


class Page(_Model):
    """A page of text the participant reads and confirms."""

    title: Text
    text: Text
    button_label: Text = "Continue"


class Consent(Page):
    button_label: Text = "I agree"
    decline_label: Text = "I do not agree"


class Variant(_Model):
    """A task variant (e.g. the object handed over); its prompt tells the participant the goal."""

    name: Slug
    prompt: str = ""


class Block(_Model):
    name: Slug
    title: Text
    description: str = ""
    domain: Slug = Field(description="a registered domain, e.g. synthetic-d6 or jaco-handover")
    algorithms: list[Algorithm] = Field(min_length=1)
    variants: list[Variant] = Field(min_length=1)

    @field_validator("variants", mode="before")
    @classmethod
    def _variant_names(cls, value: Any) -> Any:
        # A bare string is shorthand for a variant without a prompt.
        if isinstance(value, list):
            return [{"name": v} if isinstance(v, str) else v for v in value]
        return value

    pairing: Literal["balanced", "same_variant"] = Field(
        default="balanced",
        description="balanced: each trial pairs one algorithm with its own variant (as many "
        "variants as algorithms), every algorithm meeting every variant equally often; "
        "same_variant: every trial of the block uses one variant, which is balanced across "
        "participants",
    )

    @model_validator(mode="after")
    def _pairing(self) -> Block:
        if len(set(self.algorithms)) != len(self.algorithms):
            raise ValueError("algorithms: each algorithm may appear once per block")
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError(
                "variants: variant names must be distinct (for every trial of the block on "
                "one variant, list it once and set `pairing: same_variant`)"
            )
        if self.pairing == "balanced" and len(self.variants) != len(self.algorithms):
            raise ValueError(
                f"every trial pairs one algorithm with one variant, so the block needs as many "
                f"variants as algorithms ({len(self.algorithms)}), not {len(self.variants)} "
                "(or `pairing: same_variant` to run every trial on one variant)"
            )
        return self

    @property
    def n_trials(self) -> int:
        return len(self.algorithms)


def _option_field(option: Option) -> Any:
    """The pydantic field of one generator option, from its declaration.

    An interval's range applies to both of its ends.
    """
    if option.kind == "interval":
        end = Annotated[float, Field(gt=option.gt, ge=option.ge, le=option.le)]
        return (tuple[end, end], Field(default=option.default, description=option.description))
    if option.kind == "choice":
        return (
            Literal[option.choices],
            Field(default=option.default, description=option.description),
        )
    annotation = float if option.kind == "float" else int
    field = Field(
        default=option.default,
        description=option.description,
        gt=option.gt,
        ge=option.ge,
        le=option.le,
    )
    return (annotation, field)


# The generator options of every registered generator, as protocol fields
# (sigma, n_samples, bounds, ...): declared once, beside each generator.
_GeneratorOptions: type[BaseModel] = create_model(
    "GeneratorOptions",
    __base__=_Model,
    **{name: _option_field(option) for name, option in protocol_options().items()},
)

if TYPE_CHECKING:
    _OptimizerBase = _Model
else:
    _OptimizerBase = _GeneratorOptions


class Optimizer(_OptimizerBase):
    """Settings of each trial's query generator and belief (the paper's user-study values).

    Besides the belief settings below, every option a registered generator
    declares (``preflab.algorithms.options``) is a setting here; a generator
    receives only its own.
    """

    k: int = Field(default=3, ge=2, le=8, description="candidates per query")
    n_particles: int = Field(
        default=10_000, ge=100, le=MAX_PARTICLES, description="particles of the belief"
    )
    rationality: float = Field(
        default=10.0, gt=0, le=1000, description="Plackett-Luce rationality (beta)"
    )
    # The belief resamples (with Metropolis-Hastings moves) when its effective
    # sample size drops below ess_threshold * n_particles; 0 never resamples,
    # which is the plain importance weighting of the paper's code. Unset: the
    # numerical core's defaults.
    ess_threshold: float | None = Field(default=None, ge=0.0, le=1.0)
    mh_steps: int | None = Field(default=None, ge=0, le=100)

    @model_validator(mode="after")
    def _check(self) -> Optimizer:
        for name, option in protocol_options().items():
            if option.kind == "interval":
                lo, hi = getattr(self, name)
                if not lo < hi:
                    raise ValueError(f"{name}: lower bound {lo} must be below upper bound {hi}")
        n_samples = getattr(self, "n_samples", None)
        if n_samples is not None and n_samples < self.k:
            raise ValueError(f"n_samples ({n_samples}) must be at least k ({self.k})")
        return self

    def generator_options(self, algorithm: str) -> dict[str, Any]:
        """The keyword arguments of ``algorithm``'s generator, from these settings."""
        options = {}
        for option in GENERATORS[algorithm].options:
            value = getattr(self, option.name)
            options[option.name] = tuple(value) if option.kind == "interval" else value
        return options


class Trials(_Model):
    min_iterations: int = Field(
        default=6, ge=1, le=MAX_ITERATIONS, description="rankings before 'finish' is allowed"
    )
    max_iterations: int = Field(
        default=10, ge=1, le=MAX_ITERATIONS, description="rankings after which the trial ends"
    )

    @model_validator(mode="after")
    def _order(self) -> Trials:
        if self.min_iterations > self.max_iterations:
            raise ValueError(
                f"min_iterations ({self.min_iterations}) exceeds max_iterations "
                f"({self.max_iterations})"
            )
        return self


class Counterbalancing(_Model):
    """Which condition orders participants get (see ``protocols.counterbalance``)."""

    method: Literal["balanced_latin_square", "random", "explicit"] = Field(
        default="balanced_latin_square",
        description="balanced_latin_square: block order, algorithm order, variant position "
        "and algorithm-variant pairing balanced independently; random: drawn per participant; "
        "explicit: the orders listed in `orders`",
    )
    orders: list[dict[Slug, list[str]]] | None = Field(
        default=None,
        description="explicit orders: each a mapping from block name (in the order done) to "
        "its trials as 'algorithm:variant', e.g. {physical: [cmaes-ig:marker, cmaes:cup]}",
    )
    version: Literal[1, 2] = Field(
        default=2,
        description="2: the design above; 1: the design of studies created before it "
        "(variants shifted with the algorithm order, so a variant could stay tied to a trial "
        "position), kept for them",
    )

    @model_validator(mode="after")
    def _orders(self) -> Counterbalancing:
        if self.method == "explicit" and not self.orders:
            raise ValueError("method explicit needs `orders`: the list of condition orders")
        if self.method != "explicit" and self.orders is not None:
            raise ValueError(f"`orders` belong to method explicit, not {self.method}")
        return self


ScaleValue = Annotated[int, Field(ge=-1000, le=1000)]


class ScaleLabel(_Model):
    value: ScaleValue
    label: Text


class Scale(_Model):
    min: ScaleValue
    max: ScaleValue
    labels: list[ScaleLabel] = Field(default_factory=list)

    @field_validator("labels", mode="before")
    @classmethod
    def _mapping(cls, value: Any) -> Any:
        # YAML authors write `labels: {0: Strongly disagree, 8: Strongly agree}`.
        if isinstance(value, dict):
            return [{"value": k, "label": v} for k, v in value.items()]
        if isinstance(value, list) and value and not all(isinstance(v, dict) for v in value):
            raise ValueError(
                "labels map scale values to their words, e.g. "
                "`labels: {1: Strongly disagree, 7: Strongly agree}`; a list of words does "
                "not say which value each belongs to"
            )
        return value

    @model_validator(mode="after")
    def _check(self) -> Scale:
        if self.min >= self.max:
            raise ValueError(f"min ({self.min}) must be below max ({self.max})")
        values = [label.value for label in self.labels]
        if len(set(values)) != len(values):
            raise ValueError("labels: each scale value may be labelled once")
        outside = [v for v in values if not self.min <= v <= self.max]
        if outside:
            raise ValueError(f"labels: values {outside} lie outside {self.min}..{self.max}")
        return self


class Item(_Model):
    id: Slug
    # Named `construct` in the file and on the wire; the attribute differs only
    # because pydantic models already have a `construct` method.
    construct_name: Text = Field(alias="construct")
    text: Text
    attention_check: int | None = Field(
        default=None,
        description="an instructed-response item (e.g. 'select 2 for this row'): the value "
        "asked for; its answers are recorded as passed or failed and kept out of the scales",
    )

    @model_validator(mode="before")
    @classmethod
    def _attention_construct(cls, value: Any) -> Any:
        # An attention check measures no construct of its own; one need not be named.
        if isinstance(value, dict) and value.get("attention_check") is not None:
            value = {"construct": ATTENTION_CONSTRUCT, **value}
        return value

    reverse: bool = Field(
        default=False,
        description="reverse-keyed: agreeing means less of the construct; the analysis "
        "scores it as scale min + max - answer",
    )


class Questionnaire(_Model):
    title: Text = "About this trial"
    prompt: str = ""
    scale: Scale
    items: list[Item] = Field(min_length=1)
    shuffle_items: bool = Field(False, description="show items in a per-participant order")

    @model_validator(mode="after")
    def _unique(self) -> Questionnaire:
        ids = [item.id for item in self.items]
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        if dupes:
            raise ValueError(f"items: duplicate item ids {dupes}")
        outside = [
            item.id
            for item in self.items
            if item.attention_check is not None
            and not self.scale.min <= item.attention_check <= self.scale.max
        ]
        if outside:
            raise ValueError(
                f"items {outside}: attention_check must be a value of the scale "
                f"{self.scale.min}..{self.scale.max}"
            )
        return self


class BlockRanking(_Model):
    enabled: bool = True
    title: Text = "Compare the trials"
    prompt: Text = "Rank the trials of this part from most to least preferred."


class Completion(_Model):
    message: Text = "Thank you for taking part."
    code: str | None = Field(default=None, description="completion code shown (e.g. for Prolific)")
    redirect_url: str | None = Field(
        default=None, description="where to send the participant; '{code}' is replaced by the code"
    )

    @field_validator("redirect_url")
    @classmethod
    def _http(cls, value: str | None) -> str | None:
        if value is not None and not value.startswith(("https://", "http://")):
            raise ValueError("must start with https:// or http://")
        return value


class Exclusions(_Model):
    """Who `preflab analyze` leaves out by default (the command line can override each)."""

    simulated: bool = Field(default=True, description="participants made by `preflab pilot`")
    incomplete: bool = Field(default=True, description="participants who did not reach the end")
    flags: list[Slug] = Field(
        default_factory=list,
        description="data-quality flags that exclude a participant, when the export has them",
    )


class Analysis(_Model):
    """How `preflab analyze` tests the study (defaults: the paper's tests, Holm-corrected)."""

    alpha: float = Field(default=0.05, gt=0, lt=1, description="significance level")
    correction: Correction = Field(
        default=Correction.holm, description="correction over each family of pairwise tests"
    )
    zero_method: ZeroMethod = Field(
        default=ZeroMethod.wilcox,
        description="zero differences in the Wilcoxon test: dropped, or ranked (Pratt)",
    )
    exclude: Exclusions = Exclusions()


class Protocol(_Model):
    """One study's design. See ``study_protocols/README.md`` for an annotated example."""

    name: Slug
    title: Text = Field(description="shown to participants")
    description: str = ""
    seed: int | None = Field(
        default=None,
        ge=0,
        lt=2**63,
        description="study seed, 0 to 2^63 - 1 (default: drawn at creation)",
    )
    consent: Consent
    instructions: Page
    optimizer: Optimizer = Optimizer()
    trials: Trials = Trials()
    counterbalancing: Counterbalancing = Counterbalancing()
    blocks: list[Block] = Field(min_length=1)
    questionnaire: Questionnaire | None = None
    block_ranking: BlockRanking = BlockRanking()
    completion: Completion = Completion()
    # Online studies (see protocols/online.py): how people arrive and are balanced, how a
    # session can end, and the checks a protocol may ask for.
    entry: Entry = Entry()
    assignment: Assignment = Assignment()
    outcomes: Outcomes = Outcomes()
    device_check: DeviceCheck | None = None
    comprehension: Comprehension | None = None
    survey: Survey | None = None
    viewing: Viewing = Viewing()
    quality: Quality = Quality()
    analysis: Analysis = Analysis()

    @model_validator(mode="after")
    def _unique_blocks(self) -> Protocol:
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError("blocks: block names must be distinct")
        for n, order in enumerate(self.counterbalancing.orders or []):
            problem = self._explicit_order_problem(order)
            if problem:
                raise ValueError(f"counterbalancing.orders.{n}: {problem}")
        return self

    def _explicit_order_problem(self, order: dict[str, list[str]]) -> str | None:
        """What is wrong with one explicit condition order, or None."""
        if sorted(order) != sorted(b.name for b in self.blocks):
            return (
                f"must list every block once, got {list(order)} for blocks "
                f"{[b.name for b in self.blocks]}"
            )
        for name, trials in order.items():
            block = self.block(name)
            pairs = [t.split(":", 1) if ":" in t else [t, ""] for t in trials]
            algorithms = [a for a, _ in pairs]
            if sorted(algorithms) != sorted(block.algorithms):
                return (
                    f"block {name}: the trials must run each of {block.algorithms} once, "
                    f"got {algorithms}"
                )
            variants = [v for _, v in pairs]
            known = [v.name for v in block.variants]
            unknown = [v for v in variants if v not in known]
            if unknown:
                return f"block {name}: unknown variants {unknown} (the block has {known})"
            if block.pairing == "balanced" and len(set(variants)) != len(variants):
                return f"block {name}: each variant once per order (pairing balanced)"
            if block.pairing == "same_variant" and len(set(variants)) != 1:
                return f"block {name}: one variant for every trial (pairing same_variant)"
        return None

    @classmethod
    def from_study(cls, data: dict[str, Any]) -> Protocol:
        """The protocol stored with a study, validated without the rules for its texts
        (``online.shown_text``): they may be newer than the study, which must keep running."""
        return cls.model_validate(data, context={STORED_PROTOCOL: True})

    @property
    def n_trials(self) -> int:
        return sum(b.n_trials for b in self.blocks)

    def completion_page(self, outcome: str) -> OutcomePage:
        """The page this protocol gives a session that ended with ``outcome`` (an ``Outcome``):
        its message, code and redirect as written, ``completed`` falling back to the
        protocol's ``completion``. What the participant sees (default messages, the code in
        the redirect) is the session document's ``completion``."""
        kind = Outcome(outcome)
        if kind == Outcome.completed:
            return self.outcomes.completed or OutcomePage(
                message=self.completion.message,
                code=self.completion.code,
                redirect_url=self.completion.redirect_url,
            )
        page: OutcomePage = getattr(self.outcomes, kind.value)
        return page

    def block(self, name: str) -> Block:
        for block in self.blocks:
            if block.name == name:
                return block
        raise KeyError(name)
