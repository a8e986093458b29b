/**
 * The foot of the ranking screen: Reset, what Submit still waits for, Submit ranking, and
 * Finish this trial, which asks first (its question takes the buttons' place).
 */
import { type RefObject, useEffect, useRef } from "react";
import type { SessionDocument } from "../../api";
import { Confirm } from "../../components/Confirm";
import { FormFooter } from "../../components/FormFooter";
import type { Busy } from "./useRankingSubmit";

/**
 * The question replaces the buttons, so focus goes to its way back (and, on the way back, to
 * the button that asked); a keyboard user is never left on a button that disappeared. Gives
 * the ref of Finish this trial.
 */
export function useFinishFocus(
  confirmFinish: boolean,
  helpId: string,
): RefObject<HTMLButtonElement | null> {
  const finishButton = useRef<HTMLButtonElement>(null);
  const confirmShown = useRef(false);
  useEffect(() => {
    if (confirmFinish) {
      document
        .getElementById(`${helpId}-finish`)
        ?.closest(".confirm")
        ?.querySelector<HTMLButtonElement>("button")
        ?.focus();
    } else if (confirmShown.current) {
      finishButton.current?.focus();
    }
    confirmShown.current = confirmFinish;
  }, [confirmFinish, helpId]);
  return finishButton;
}

export function RankingFooter({
  trial,
  helpId,
  error,
  busy,
  complete,
  canReset,
  canSubmit,
  hint,
  confirmFinish,
  setConfirmFinish,
  submitButton,
  finishButton,
  onReset,
  onSubmit,
  onFinish,
}: {
  trial: NonNullable<SessionDocument["trial"]>;
  helpId: string;
  error: string | null;
  busy: Busy;
  /** Every rank is filled (then the question says the ranking on screen is not sent). */
  complete: boolean;
  canReset: boolean;
  canSubmit: boolean;
  hint: string;
  confirmFinish: boolean;
  setConfirmFinish: (asking: boolean) => void;
  submitButton: RefObject<HTMLButtonElement | null>;
  finishButton: RefObject<HTMLButtonElement | null>;
  onReset: () => void;
  onSubmit: () => void;
  onFinish: () => void;
}) {
  return (
    <FormFooter
      error={error}
      errorTestId="error"
      confirm={
        confirmFinish && (
          <Confirm
            id={`${helpId}-finish`}
            question="Finish this trial now?"
            backLabel="Keep ranking"
            onBack={() => setConfirmFinish(false)}
            confirmLabel="Finish this trial"
            confirmTestId="finish-trial-confirm"
            disabled={busy !== null}
            onConfirm={onFinish}
          >
            You will see no more queries in it
            {complete ? "; the ranking on the screen is not sent" : ""}. Your {trial.iteration}{" "}
            submitted ranking{trial.iteration === 1 ? " is" : "s are"} kept.
          </Confirm>
        )
      }
      secondary={{
        testId: "reset",
        label: "Reset",
        disabled: busy !== null || !canReset,
        onClick: onReset,
      }}
      hint={{ id: `${helpId}-submit`, text: hint, testId: "submit-hint" }}
      primary={{
        ref: submitButton,
        testId: "submit",
        label: "Submit ranking",
        busyLabel: "Submitting…",
        busy: busy === "submit",
        disabled: !canSubmit,
        onClick: onSubmit,
      }}
      after={
        <button
          ref={finishButton}
          type="button"
          className="finish"
          data-testid="finish-trial"
          disabled={!trial.can_finish || busy !== null}
          title={trial.can_finish ? undefined : `Available after ${trial.min_iterations} rankings`}
          onClick={() => setConfirmFinish(true)}
        >
          Finish this trial
        </button>
      }
    />
  );
}
