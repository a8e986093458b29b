/** View Predicted Best: plays what the model now thinks the participant likes most. */
export function PredictedBestControl({
  available,
  disabled,
  helpId,
  onView,
}: {
  /** Whether the trial offers it yet (not before the first ranking). */
  available: boolean;
  /** Set while the viewer is fetching an item. */
  disabled: boolean;
  helpId: string;
  onView: () => void;
}) {
  return (
    <div className="predicted-box">
      <button
        type="button"
        className="predicted"
        data-testid="predicted-best"
        disabled={disabled || !available}
        aria-describedby={available ? undefined : `${helpId}-predicted`}
        onClick={onView}
      >
        View Predicted Best
      </button>
      {!available && (
        <p className="predicted-note" id={`${helpId}-predicted`}>
          Available after your first ranking (until then nothing is known about what you prefer).
        </p>
      )}
    </div>
  );
}
