/**
 * The comprehension check after the instructions: the protocol's
 * multiple-choice questions, every one required, with the instructions at
 * hand to read again. Produces `POST comprehension {answers: {question id:
 * option}}`.
 *
 * The server marks the answers. After a wrong attempt the same screen shows
 * which questions were wrong (their answers are cleared, the right ones
 * kept) and how many attempts are left; a wrong last attempt ends the
 * session as screened out (the server sends the end page).
 */
import { useEffect, useRef, useState } from "react";
import type { SessionDocument } from "../api";
import { FormFooter } from "../components/FormFooter";
import { useAnnounce } from "../components/LiveRegion";
import { TextBlock } from "../components/TextBlock";
import { questionNumbers, restoreChoices } from "../lib/comprehension";
import { loadAnswers, prune, saveAnswers } from "../lib/draft";
import type { ParticipantContext } from "./context";
import { useSubmitAnswers } from "./useAction";

const SCREEN_ID = "comprehension";

export function ComprehensionScreen({
  doc,
  ctx,
}: {
  doc: SessionDocument;
  ctx: ParticipantContext;
}) {
  const c = doc.comprehension;
  const announce = useAnnounce();
  const [answers, setAnswers] = useState<Record<string, string>>(() =>
    c ? restoreChoices(c, loadAnswers(ctx.storage, ctx.token, SCREEN_ID)) : {},
  );
  const { busy, error, submit: submitAnswers } = useSubmitAnswers(ctx, announce);
  const [showMissing, setShowMissing] = useState(false);
  const summary = useRef<HTMLDivElement>(null);
  const seenAttempt = useRef(c?.attempt ?? 1);

  useEffect(() => {
    prune(ctx.storage, ctx.token, SCREEN_ID);
  }, [ctx]);
  useEffect(() => {
    saveAnswers(ctx.storage, ctx.token, SCREEN_ID, { attempt: seenAttempt.current, answers });
  }, [ctx, answers]);
  // A new attempt after a wrong one (the server's next document for this same screen).
  useEffect(() => {
    if (!c || c.attempt === seenAttempt.current) return;
    const before = seenAttempt.current;
    seenAttempt.current = c.attempt;
    setAnswers((a) => restoreChoices(c, { attempt: before, answers: a }));
    setShowMissing(false);
    summary.current?.focus();
  }, [c]);

  if (!c) {
    return (
      <main className="page narrow" data-step="comprehension">
        <h1>Check your understanding</h1>
        <p role="alert">The questions could not be loaded.</p>
        <button type="button" onClick={() => void ctx.refresh()}>
          Try again
        </button>
      </main>
    );
  }

  const left = c.max_attempts - c.attempt + 1;
  const missing = c.questions.filter((q) => !(q.id in answers)).map((q) => q.id);

  const submit = async (): Promise<void> => {
    if (missing.length > 0) {
      setShowMissing(true);
      document
        .querySelector<HTMLInputElement>(
          `[data-testid="question-${CSS.escape(missing[0] as string)}"] input`,
        )
        ?.focus();
      announce(
        `${missing.length} question${missing.length === 1 ? "" : "s"} still need an answer.`,
        "assertive",
      );
      return;
    }
    await submitAnswers(
      () => ctx.api.answerComprehension(answers),
      (next) => {
        if (next.step !== "comprehension") return ["Answers received.", "polite"];
        const n = next.comprehension?.wrong.length ?? 0;
        return [
          `${n} answer${n === 1 ? " was" : "s were"} not right. Please try again.`,
          "assertive",
        ];
      },
    );
  };

  return (
    <main className="page narrow" data-step="comprehension" data-attempt={c.attempt}>
      <h1>{c.title || "Check your understanding"}</h1>
      {c.prompt && <p className="task-prompt">{c.prompt}</p>}
      <details className="reread" data-testid="reread-instructions">
        <summary>Read the instructions again</summary>
        <div className="prose">
          <h2>{c.instructions.title}</h2>
          <TextBlock text={c.instructions.text} />
        </div>
      </details>
      {c.wrong.length > 0 ? (
        <div
          className="attempt-summary wrong"
          role="alert"
          tabIndex={-1}
          ref={summary}
          data-testid="comprehension-wrong"
        >
          <p>
            <strong>
              Not quite: {c.wrong.length === 1 ? "the answer" : "the answers"} to{" "}
              {questionNumbers(c, c.wrong)} {c.wrong.length === 1 ? "was" : "were"} not right.
            </strong>{" "}
            You may read the instructions again above, then answer{" "}
            {c.wrong.length === 1 ? "it" : "them"} once more.
          </p>
          <p data-testid="attempts-left">
            {left === 1
              ? "This is your last attempt: if an answer is still not right, the study ends here."
              : `You have ${left} attempts left.`}
          </p>
        </div>
      ) : (
        <p className="hint" data-testid="attempts-left">
          {c.max_attempts === 1
            ? "You have one attempt: if an answer is not right, the study ends here."
            : `You have ${c.max_attempts} attempts; every question needs the right answer to go on.`}
        </p>
      )}
      <form
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
      >
        {c.questions.map((q, n) => {
          const isWrong = c.wrong.includes(q.id) && !(q.id in answers);
          const isMissing = showMissing && missing.includes(q.id);
          const noteId = `${q.id}-note`;
          return (
            <fieldset
              key={q.id}
              className={`question${isWrong ? " wrong" : ""}${isMissing ? " missing" : ""}`}
              data-testid={`question-${q.id}`}
              data-wrong={c.wrong.includes(q.id) || undefined}
              aria-invalid={isWrong || isMissing || undefined}
              aria-describedby={isWrong || isMissing ? noteId : undefined}
            >
              <legend>
                <span className="likert-number">{n + 1}.</span> {q.text}
              </legend>
              <div className="choices">
                {q.options.map((option) => (
                  <label key={option} className="choice">
                    <input
                      type="radio"
                      name={`question-${q.id}`}
                      value={option}
                      checked={answers[q.id] === option}
                      onChange={() => setAnswers((a) => ({ ...a, [q.id]: option }))}
                    />{" "}
                    {option}
                  </label>
                ))}
              </div>
              {(isWrong || isMissing) && (
                <p className="missing-note" id={noteId}>
                  {isWrong
                    ? "Your answer was not right; please choose again."
                    : "Please answer this question."}
                </p>
              )}
            </fieldset>
          );
        })}
        <FormFooter
          error={error}
          hint={{
            id: "comprehension-progress",
            text: (
              <>
                {c.questions.length - missing.length} of {c.questions.length} answered
                {c.max_attempts > 1 && ` · attempt ${c.attempt} of ${c.max_attempts}`}
              </>
            ),
          }}
          primary={{ testId: "submit", label: "Check my answers", busyLabel: "Checking…", busy }}
        />
      </form>
    </main>
  );
}
