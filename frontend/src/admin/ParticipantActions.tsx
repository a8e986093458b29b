/**
 * What a researcher can do to one participant's data from the participants
 * table: exclude them from analysis with a reason (nothing is deleted; undone
 * with "Include again"), or withdraw them, which deletes every row they have
 * and so asks first: the label must be typed again, as the API requires.
 */
import { useId, useState } from "react";
import type { ParticipantProgress } from "../api";
import { useAnnounce } from "../components/LiveRegion";
import { type AdminContext, useApi } from "./context";

type Open = null | "exclude" | "withdraw";

export function ParticipantActions({
  ctx,
  studyId,
  participant: p,
  onChanged,
}: {
  ctx: AdminContext;
  studyId: string;
  participant: ParticipantProgress;
  onChanged: () => void;
}) {
  const announce = useAnnounce();
  const { run, error, setError } = useApi(ctx);
  const [open, setOpen] = useState<Open>(null);
  const [reason, setReason] = useState("");
  const [typed, setTyped] = useState("");
  const [busy, setBusy] = useState(false);
  const id = useId();

  const close = (): void => {
    setOpen(null);
    setReason("");
    setTyped("");
    setError(null);
  };

  const exclude = async (excluded: boolean): Promise<void> => {
    if (excluded && !reason.trim()) {
      setError({ message: "Say why (the analysis lists the reason).", problems: [] });
      return;
    }
    setBusy(true);
    const done = await run((api) =>
      api.setExclusion(studyId, String(p.id), excluded, excluded ? reason.trim() : null),
    );
    setBusy(false);
    if (!done) return;
    announce(excluded ? `${p.label} is excluded from analysis.` : `${p.label} is included again.`);
    close();
    onChanged();
  };

  const withdraw = async (): Promise<void> => {
    setBusy(true);
    const done = await run((api) =>
      api.withdraw(studyId, String(p.id), {
        confirm_label: typed,
        reason: reason.trim() || null,
      }),
    );
    setBusy(false);
    if (!done) return;
    const rows = Object.values(done.rows_deleted).reduce((a, b) => a + b, 0);
    announce(`${p.label} withdrawn: ${rows} rows deleted.`);
    close();
    onChanged();
  };

  if (open === "exclude") {
    return (
      <form
        className="row-form"
        data-testid="exclude-form"
        onSubmit={(e) => {
          e.preventDefault();
          void exclude(true);
        }}
      >
        <label htmlFor={`${id}-reason`}>Why exclude {p.label}?</label>
        <input
          id={`${id}-reason`}
          value={reason}
          maxLength={500}
          onChange={(e) => setReason(e.target.value)}
          data-testid="exclude-reason"
          autoFocus
        />
        {error && (
          <p className="error" role="alert">
            {error.message}
          </p>
        )}
        <div className="row-buttons">
          <button type="button" className="small secondary" onClick={close}>
            Cancel
          </button>
          <button type="submit" className="small" disabled={busy} data-testid="exclude-confirm">
            Exclude
          </button>
        </div>
      </form>
    );
  }

  if (open === "withdraw") {
    const matches = typed === p.label;
    return (
      <form
        className="row-form confirm"
        data-testid="withdraw-form"
        onSubmit={(e) => {
          e.preventDefault();
          if (matches) void withdraw();
        }}
      >
        <p>
          <strong>Delete every row of {p.label}?</strong> Their rankings, answers, plays and
          timeline go from every table and cannot be brought back; only the record that they were
          withdrawn stays.
        </p>
        <label htmlFor={`${id}-label`}>
          Type <code>{p.label}</code> to confirm
        </label>
        <input
          id={`${id}-label`}
          value={typed}
          autoComplete="off"
          onChange={(e) => setTyped(e.target.value)}
          data-testid="withdraw-label"
          autoFocus
        />
        <label htmlFor={`${id}-why`}>Reason (optional, recorded)</label>
        <input
          id={`${id}-why`}
          value={reason}
          maxLength={500}
          onChange={(e) => setReason(e.target.value)}
          data-testid="withdraw-reason"
        />
        {error && (
          <p className="error" role="alert">
            {error.message}
          </p>
        )}
        <div className="row-buttons">
          <button type="button" className="small secondary" onClick={close}>
            Keep the data
          </button>
          <button
            type="submit"
            className="small danger"
            disabled={busy || !matches}
            data-testid="withdraw-confirm"
          >
            {busy ? "Deleting…" : "Withdraw and delete"}
          </button>
        </div>
      </form>
    );
  }

  return (
    <div className="row-buttons">
      {p.excluded_at ? (
        <button
          type="button"
          className="small secondary"
          disabled={busy}
          data-testid="include-again"
          onClick={() => void exclude(false)}
        >
          Include again
        </button>
      ) : (
        <button
          type="button"
          className="small secondary"
          data-testid="exclude"
          aria-label={`Exclude ${p.label} from analysis`}
          onClick={() => setOpen("exclude")}
        >
          Exclude…
        </button>
      )}
      <button
        type="button"
        className="small secondary"
        data-testid="withdraw"
        aria-label={`Withdraw ${p.label}'s data`}
        onClick={() => setOpen("withdraw")}
      >
        Withdraw…
      </button>
      {error && (
        <p className="error" role="alert">
          {error.message}
        </p>
      )}
    </div>
  );
}
