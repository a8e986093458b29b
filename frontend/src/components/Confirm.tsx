/**
 * "Are you sure?" for a step that ends the session (declining consent, leaving at the device
 * check): the question, a way back, and the final button.
 */
import type { ReactNode } from "react";

export function Confirm({
  id,
  question,
  children,
  backLabel,
  onBack,
  confirmLabel,
  confirmTestId,
  disabled,
  onConfirm,
}: {
  id: string;
  question: string;
  /** What follows if they confirm. */
  children: ReactNode;
  backLabel: string;
  onBack: () => void;
  confirmLabel: string;
  confirmTestId: string;
  disabled: boolean;
  onConfirm: () => void;
}) {
  return (
    <div className="confirm" role="group" aria-labelledby={id}>
      <p id={id}>
        <strong>{question}</strong> {children}
      </p>
      <div className="actions">
        <button type="button" className="secondary" onClick={onBack}>
          {backLabel}
        </button>
        <button type="button" data-testid={confirmTestId} disabled={disabled} onClick={onConfirm}>
          {confirmLabel}
        </button>
      </div>
    </div>
  );
}
