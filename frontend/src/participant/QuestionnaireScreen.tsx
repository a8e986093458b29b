/**
 * The questionnaire after each trial: the protocol's Likert items, every one
 * required, on the protocol's scale. Produces `{answers: {item id: value}}`.
 */
import { useEffect, useMemo, useRef, useState } from "react";
import type { SessionDocument } from "../api";
import { FormFooter } from "../components/FormFooter";
import { useAnnounce } from "../components/LiveRegion";
import { loadAnswers, prune, saveAnswers } from "../lib/draft";
import { anchorLabels, cleanAnswers, scaleValues, unanswered } from "../lib/likert";
import type { ParticipantContext } from "./context";
import { useSubmitAnswers } from "./useAction";

export function QuestionnaireScreen({
  doc,
  ctx,
}: {
  doc: SessionDocument;
  ctx: ParticipantContext;
}) {
  const q = doc.questionnaire;
  const announce = useAnnounce();
  const screenId = `questionnaire:${doc.trial?.id ?? "?"}`;
  const [answers, setAnswers] = useState<Record<string, number>>(() =>
    q ? cleanAnswers(q, loadAnswers(ctx.storage, ctx.token, screenId)) : {},
  );
  const { busy, error, submit: submitAnswers } = useSubmitAnswers(ctx, announce);
  const [showMissing, setShowMissing] = useState(false);
  const shownAt = useRef(performance.now());

  useEffect(() => {
    prune(ctx.storage, ctx.token, screenId);
  }, [ctx, screenId]);
  useEffect(() => {
    saveAnswers(ctx.storage, ctx.token, screenId, answers);
  }, [ctx, screenId, answers]);

  const values = useMemo(() => (q ? scaleValues(q.scale) : []), [q]);
  const anchors = useMemo(() => (q ? anchorLabels(q.scale) : new Map<number, string>()), [q]);

  if (!q) {
    return (
      <main className="page narrow" data-step="questionnaire">
        <h1>Questionnaire</h1>
        <p role="alert">The questionnaire could not be loaded.</p>
        <button type="button" onClick={() => void ctx.refresh()}>
          Try again
        </button>
      </main>
    );
  }

  const missing = unanswered(q, answers);
  const submit = async (): Promise<void> => {
    if (missing.length > 0) {
      setShowMissing(true);
      const first = document.querySelector<HTMLInputElement>(
        `[data-testid="likert-${CSS.escape(missing[0] as string)}"] input`,
      );
      first?.focus();
      announce(`${missing.length} statements still need an answer.`, "assertive");
      return;
    }
    await submitAnswers(() => ctx.api.submitQuestionnaire(answers));
  };

  return (
    <main className="page questionnaire" data-step="questionnaire">
      <h1>{q.title || "About the trial you just finished"}</h1>
      {q.prompt && <p className="task-prompt">{q.prompt}</p>}
      <p>
        Choose one answer per statement, from {q.scale.min}
        {anchors.get(q.scale.min) ? ` (${anchors.get(q.scale.min)})` : ""} to {q.scale.max}
        {anchors.get(q.scale.max) ? ` (${anchors.get(q.scale.max)})` : ""}. All statements are
        required.
      </p>
      <form
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
        data-elapsed-start={Math.round(shownAt.current)}
      >
        {q.items.map((item, n) => {
          const isMissing = showMissing && missing.includes(item.id);
          return (
            <fieldset
              key={item.id}
              className={`likert${isMissing ? " missing" : ""}`}
              data-testid={`likert-${item.id}`}
              aria-invalid={isMissing || undefined}
              aria-describedby={isMissing ? `${item.id}-missing` : undefined}
            >
              <legend>
                <span className="likert-number">{n + 1}.</span> {item.text}
              </legend>
              <div
                className="likert-scale"
                role="radiogroup"
                aria-label={item.text}
                // One column per point: equally spaced whatever the anchors' lengths.
                style={{ gridTemplateColumns: `repeat(${values.length}, minmax(0, 1fr))` }}
              >
                {values.map((v) => {
                  const anchor = anchors.get(v);
                  return (
                    <label key={v} className="likert-option">
                      <input
                        type="radio"
                        name={`likert-${item.id}`}
                        value={v}
                        checked={answers[item.id] === v}
                        aria-label={anchor ? `${v}, ${anchor}` : String(v)}
                        onChange={() => setAnswers((a) => ({ ...a, [item.id]: v }))}
                      />
                      <span className="likert-value" aria-hidden="true">
                        {v}
                      </span>
                      {anchor && (
                        <span className="likert-anchor" aria-hidden="true">
                          {anchor}
                        </span>
                      )}
                    </label>
                  );
                })}
              </div>
              {isMissing && (
                <p className="missing-note" id={`${item.id}-missing`}>
                  Please answer this statement.
                </p>
              )}
            </fieldset>
          );
        })}
        <FormFooter
          error={error}
          hint={{
            id: "q-progress",
            text: (
              <>
                {q.items.length - missing.length} of {q.items.length} answered
              </>
            ),
          }}
          primary={{ testId: "submit", label: "Continue", busyLabel: "Sending…", busy }}
        />
      </form>
    </main>
  );
}
