/** Where the participant is: the part and trial, the query of the trial, the study's progress. */
import type { SessionDocument } from "../../api";

export function TrialHeader({
  doc,
  trial,
}: {
  doc: SessionDocument;
  trial: NonNullable<SessionDocument["trial"]>;
}) {
  const position = trial.iteration + 1;
  return (
    <header className="trial-header">
      <h1>
        {doc.block && doc.block.n_blocks > 1
          ? `Part ${doc.block.index + 1} of ${doc.block.n_blocks} · `
          : ""}
        {trial.label || `Trial ${trial.index + 1}`}
        {doc.block ? ` of ${doc.block.n_trials}` : ""}
      </h1>
      <p className="iteration" data-testid="iteration" aria-live="polite">
        Query {position} of at most {trial.max_iterations}
        {trial.can_finish
          ? " · you may finish this trial whenever you are satisfied"
          : ` · you can finish this trial after ${trial.min_iterations} ranking${trial.min_iterations === 1 ? "" : "s"} (${trial.min_iterations - trial.iteration} to go)`}
      </p>
      {doc.progress && doc.progress.n_trials > 1 && (
        <p className="study-progress" data-testid="study-progress">
          <progress
            max={doc.progress.n_trials}
            value={doc.progress.trials_completed}
            aria-label="Trials completed"
          />{" "}
          {doc.progress.trials_completed} of {doc.progress.n_trials} trials done
        </p>
      )}
    </header>
  );
}
