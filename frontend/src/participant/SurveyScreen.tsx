/**
 * The survey (demographics and other questions), asked once before or after
 * the trials: single choice (radio buttons), multiple choice (check boxes),
 * numbers (checked against the item's range) and free text (with a count of
 * the characters left), each with "Prefer not to say" where the protocol
 * offers it. Produces `POST survey {answers, prefer_not_to_say}`.
 */
import { useEffect, useState } from "react";
import type { SessionDocument, SurveyItemOut } from "../api";
import { FormFooter } from "../components/FormFooter";
import { useAnnounce } from "../components/LiveRegion";
import { loadAnswers, prune, saveAnswers } from "../lib/draft";
import {
  type SurveyDraft,
  characterCount,
  cleanSurvey,
  numberRule,
  surveyBody,
  surveyProblems,
} from "../lib/survey";
import type { ParticipantContext } from "./context";
import { useSubmitAnswers } from "./useAction";

const SCREEN_ID = "survey";

export function SurveyScreen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const survey = doc.survey;
  const announce = useAnnounce();
  const [draft, setDraft] = useState<SurveyDraft>(() =>
    cleanSurvey(survey?.items ?? [], loadAnswers(ctx.storage, ctx.token, SCREEN_ID)),
  );
  const { busy, error, submit: submitAnswers } = useSubmitAnswers(ctx, announce);
  const [showProblems, setShowProblems] = useState(false);

  useEffect(() => {
    prune(ctx.storage, ctx.token, SCREEN_ID);
  }, [ctx]);
  useEffect(() => {
    saveAnswers(ctx.storage, ctx.token, SCREEN_ID, draft);
  }, [ctx, draft]);

  if (!survey) {
    return (
      <main className="page narrow" data-step="survey">
        <h1>About you</h1>
        <p role="alert">The questions could not be loaded.</p>
        <button type="button" onClick={() => void ctx.refresh()}>
          Try again
        </button>
      </main>
    );
  }

  const problems = surveyProblems(survey.items, draft);
  const setValue = (id: string, value: string | string[]): void =>
    setDraft((d) => ({ ...d, values: { ...d.values, [id]: value } }));
  const setDeclined = (id: string, declined: boolean): void =>
    setDraft((d) => ({
      ...d,
      declined: declined ? [...d.declined, id] : d.declined.filter((x) => x !== id),
    }));

  const submit = async (): Promise<void> => {
    if (problems.size > 0) {
      setShowProblems(true);
      const first = [...problems.keys()][0] as string;
      document
        .querySelector<HTMLElement>(
          `[data-testid="survey-${CSS.escape(first)}"] :is(input, textarea):not(:disabled)`,
        )
        ?.focus();
      announce(
        `${problems.size} question${problems.size === 1 ? " needs" : "s need"} your attention.`,
        "assertive",
      );
      return;
    }
    await submitAnswers(() => ctx.api.answerSurvey(surveyBody(survey.items, draft)));
  };

  return (
    <main className="page narrow survey" data-step="survey">
      <h1>{survey.title || "About you"}</h1>
      {survey.prompt && <p className="task-prompt">{survey.prompt}</p>}
      <p className="hint">Questions marked “optional” may be left out.</p>
      <form
        noValidate
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
      >
        {survey.items.map((item, n) => (
          <SurveyQuestion
            key={item.id}
            item={item}
            number={n + 1}
            draft={draft}
            problem={showProblems ? (problems.get(item.id) ?? null) : null}
            setValue={setValue}
            setDeclined={setDeclined}
          />
        ))}
        <FormFooter
          error={error}
          errorTestId="error"
          primary={{ testId: "submit", label: "Continue", busyLabel: "Sending…", busy }}
        />
      </form>
    </main>
  );
}

function SurveyQuestion({
  item,
  number,
  draft,
  problem,
  setValue,
  setDeclined,
}: {
  item: SurveyItemOut;
  number: number;
  draft: SurveyDraft;
  problem: string | null;
  setValue: (id: string, value: string | string[]) => void;
  setDeclined: (id: string, declined: boolean) => void;
}) {
  const declined = draft.declined.includes(item.id);
  const value = draft.values[item.id];
  const base = `survey-${item.id}`;
  const noteId = `${base}-note`;
  const ruleId = `${base}-rule`;
  const describedBy = [
    problem ? noteId : null,
    item.kind === "number" || item.kind === "text" ? ruleId : null,
  ]
    .filter(Boolean)
    .join(" ");
  const label = (
    <>
      <span className="likert-number">{number}.</span> {item.text}
      {!item.required && <span className="optional"> (optional)</span>}
    </>
  );

  let input;
  switch (item.kind) {
    case "single":
    case "multiple": {
      const multiple = item.kind === "multiple";
      const chosen = multiple ? (Array.isArray(value) ? value : []) : value;
      input = (
        <div className="choices">
          {multiple && (
            <p className="hint" id={ruleId}>
              Choose all that apply.
            </p>
          )}
          {item.options.map((option) => (
            <label key={option} className="choice">
              <input
                type={multiple ? "checkbox" : "radio"}
                name={base}
                value={option}
                disabled={declined}
                checked={multiple ? (chosen as string[]).includes(option) : chosen === option}
                onChange={(e) => {
                  if (!multiple) setValue(item.id, option);
                  else {
                    const list = chosen as string[];
                    setValue(
                      item.id,
                      e.target.checked ? [...list, option] : list.filter((o) => o !== option),
                    );
                  }
                }}
              />{" "}
              {option}
            </label>
          ))}
        </div>
      );
      break;
    }
    case "number":
      input = (
        <div className="field inline">
          <input
            id={`${base}-input`}
            type="text"
            inputMode={item.integer && (item.min ?? 0) >= 0 ? "numeric" : "decimal"}
            autoComplete="off"
            className="number-input"
            value={typeof value === "string" ? value : ""}
            disabled={declined}
            aria-invalid={problem ? true : undefined}
            aria-describedby={describedBy || undefined}
            onChange={(e) => setValue(item.id, e.target.value)}
          />
          <span className="hint" id={ruleId}>
            {numberRule(item)[0]?.toUpperCase() + numberRule(item).slice(1)}
          </span>
        </div>
      );
      break;
    case "text": {
      const text = typeof value === "string" ? value : "";
      const used = characterCount(text);
      const over = used > item.max_length;
      input = (
        <>
          <textarea
            id={`${base}-input`}
            className="free-text"
            rows={item.max_length > 200 ? 5 : 2}
            value={text}
            disabled={declined}
            aria-invalid={problem ? true : undefined}
            aria-describedby={describedBy || undefined}
            onChange={(e) => setValue(item.id, e.target.value)}
          />
          <p
            className={`char-count${over ? " over" : ""}`}
            id={ruleId}
            data-testid={`${base}-count`}
          >
            {over
              ? `${used - item.max_length} characters too many (at most ${item.max_length})`
              : `${item.max_length - used} of ${item.max_length} characters left`}
          </p>
        </>
      );
      break;
    }
  }

  const decline = item.prefer_not_to_say && (
    <label className="choice prefer-not">
      <input
        type="checkbox"
        checked={declined}
        data-testid={`${base}-prefer-not`}
        onChange={(e) => setDeclined(item.id, e.target.checked)}
      />{" "}
      Prefer not to say
    </label>
  );
  const note = problem && (
    <p className="missing-note" id={noteId}>
      {problem}
    </p>
  );
  const className = `question${problem ? " missing" : ""}`;

  // Choice items are groups of inputs (a fieldset); number and text items are one labelled field.
  if (item.kind === "single" || item.kind === "multiple") {
    return (
      <fieldset
        className={className}
        data-testid={base}
        aria-invalid={problem ? true : undefined}
        aria-describedby={describedBy || undefined}
      >
        <legend>{label}</legend>
        {input}
        {decline}
        {note}
      </fieldset>
    );
  }
  return (
    <div className={className} data-testid={base}>
      <label className="question-label" htmlFor={`${base}-input`}>
        {label}
      </label>
      {input}
      {decline}
      {note}
    </div>
  );
}
