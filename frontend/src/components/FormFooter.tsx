/**
 * The foot of a participant screen: why the last request failed, then the row of actions
 * (a secondary button, the hint the primary button is described by, the primary button, and
 * whatever follows it), or, while a button that asks first is asking, its question in the
 * row's place. It renders no element of its own, so the error and the row stay siblings of
 * the screen's other parts, where the page's layout and the end-to-end tests expect them.
 */
import type { ReactNode, Ref } from "react";

/** A button of the row besides the primary one. */
export interface FooterButton {
  testId: string;
  label: ReactNode;
  onClick: () => void;
  disabled?: boolean;
}

/** The screen's main action: it sends what the screen produces. */
export interface PrimaryButton {
  testId: string;
  label: ReactNode;
  /** Said instead of the label while busy ("Sending…"); without it the label stays. */
  busyLabel?: ReactNode;
  busy?: boolean;
  /** Whether it can be pressed; by default, whenever it is not busy. */
  disabled?: boolean;
  /** Without a handler of its own it submits the form it is in (Enter in a field does too). */
  onClick?: () => void;
  ref?: Ref<HTMLButtonElement>;
}

export function FormFooter({
  error,
  errorTestId,
  confirm,
  showActions = true,
  secondary,
  hint,
  primary,
  after,
}: {
  /** The last request's failure, shown as an alert (so it is read out); null for none. */
  error: string | null;
  errorTestId?: string;
  /** The question a button asked (a <Confirm>), shown instead of the row; null while none. */
  confirm?: ReactNode;
  /** False while the screen has nothing to offer yet (the device check before its result). */
  showActions?: boolean;
  secondary?: FooterButton;
  /** What is still missing before the primary button can be pressed, or that it can be. */
  hint?: { id: string; text: ReactNode; testId?: string };
  primary: PrimaryButton;
  /** Buttons after the primary one (Finish this trial). */
  after?: ReactNode;
}) {
  return (
    <>
      {error && (
        <p className="error" role="alert" data-testid={errorTestId}>
          {error}
        </p>
      )}
      {showActions &&
        (confirm ? (
          confirm
        ) : (
          <div className="actions">
            {secondary && (
              <button
                type="button"
                className="secondary"
                data-testid={secondary.testId}
                disabled={secondary.disabled}
                onClick={secondary.onClick}
              >
                {secondary.label}
              </button>
            )}
            {hint && (
              <span className="submit-hint" id={hint.id} data-testid={hint.testId}>
                {hint.text}
              </span>
            )}
            <button
              ref={primary.ref}
              type={primary.onClick ? "button" : "submit"}
              className="primary"
              data-testid={primary.testId}
              disabled={primary.disabled ?? primary.busy}
              aria-describedby={hint?.id}
              onClick={primary.onClick}
            >
              {primary.busy && primary.busyLabel !== undefined ? primary.busyLabel : primary.label}
            </button>
            {after}
          </div>
        ))}
    </>
  );
}
