/**
 * A study's participants: the table (links to share, with a QR code, condition order,
 * source, progress, outcome, quality flags, the timeline and each one's data), which kinds
 * of participant it lists, adding participants, and the withdrawals recorded.
 */
import { useCallback, useState } from "react";
import type { ParticipantProgress, WithdrawalOut } from "../api";
import { useAnnounce } from "../components/LiveRegion";
import {
  FILTER_LABELS,
  type ParticipantFilter,
  countByFilter,
  filterParticipants,
  kindOf,
} from "../lib/participantFilter";
import { type AdminContext, type ApiCall, useApi, usePolling } from "./context";
import {
  absoluteUrl,
  formatAgo,
  formatConditionOrder,
  formatOutcome,
  formatProgress,
  formatSource,
  formatTime,
} from "./format";
import { ParticipantActions } from "./ParticipantActions";
import { QrCode } from "./QrCode";

export function ParticipantsSection({
  ctx,
  studyId,
  participants,
  archived,
  onChanged,
}: {
  ctx: AdminContext;
  studyId: string;
  participants: ParticipantProgress[];
  archived: boolean;
  onChanged: () => void;
}) {
  const [filter, setFilter] = useState<ParticipantFilter>("all");
  const listed = filterParticipants(participants, filter);
  // Whose QR code is open; kept while a filter hides the table.
  const [qrFor, setQrFor] = useState<string | null>(null);

  return (
    <section className="card" aria-labelledby="participants-title">
      <h2 id="participants-title">Participants ({participants.length})</h2>
      {participants.length > 0 && (
        <FilterChoice filter={filter} counts={countByFilter(participants)} onChange={setFilter} />
      )}
      {participants.length === 0 ? (
        <p>No participants yet.</p>
      ) : listed.length === 0 ? (
        <p data-testid="participants-none">No participants of this kind.</p>
      ) : (
        <ParticipantsTable
          ctx={ctx}
          studyId={studyId}
          listed={listed}
          qrFor={qrFor}
          setQrFor={setQrFor}
          onChanged={onChanged}
        />
      )}
      <AddParticipants ctx={ctx} studyId={studyId} archived={archived} onAdded={onChanged} />
      <Withdrawals ctx={ctx} studyId={studyId} count={participants.length} />
    </section>
  );
}

/** Which participants the table lists, with how many there are of each. */
function FilterChoice({
  filter,
  counts,
  onChange,
}: {
  filter: ParticipantFilter;
  counts: Record<ParticipantFilter, number>;
  onChange: (filter: ParticipantFilter) => void;
}) {
  return (
    <fieldset className="inline-radios" data-testid="participant-filter">
      <legend>Show</legend>
      {(Object.keys(FILTER_LABELS) as ParticipantFilter[]).map((f) => (
        <label key={f}>
          <input
            type="radio"
            name="participant-filter"
            checked={filter === f}
            onChange={() => onChange(f)}
            data-testid={`filter-${f}`}
          />{" "}
          {FILTER_LABELS[f]} ({counts[f]})
        </label>
      ))}
    </fieldset>
  );
}

function ParticipantsTable({
  ctx,
  studyId,
  listed,
  qrFor,
  setQrFor,
  onChanged,
}: {
  ctx: AdminContext;
  studyId: string;
  listed: ParticipantProgress[];
  qrFor: string | null;
  setQrFor: (update: (open: string | null) => string | null) => void;
  onChanged: () => void;
}) {
  const announce = useAnnounce();
  const origin = window.location.origin;

  const copy = async (text: string, label: string): Promise<void> => {
    try {
      await navigator.clipboard.writeText(text);
      announce(`Link for ${label} copied.`);
    } catch {
      announce("Copying is blocked here; select the link and copy it by hand.", "assertive");
    }
  };

  return (
    <div className="table-scroll">
      <table className="data-table" data-testid="participants-table">
        <thead>
          <tr>
            <th scope="col">Label</th>
            <th scope="col">Link</th>
            <th scope="col">Condition order</th>
            <th scope="col">Source</th>
            <th scope="col">Progress</th>
            <th scope="col">Outcome</th>
            <th scope="col">Quality flags</th>
            <th scope="col">Last activity</th>
            <th scope="col">Timeline</th>
            <th scope="col">Data</th>
          </tr>
        </thead>
        <tbody>
          {listed.map((p) => {
            const url = absoluteUrl(p.url, origin);
            return (
              <ParticipantRow
                key={p.id}
                ctx={ctx}
                studyId={studyId}
                p={p}
                url={url}
                qrOpen={qrFor === String(p.id)}
                onCopy={() => void copy(url, p.label)}
                onToggleQr={() => setQrFor((q) => (q === String(p.id) ? null : String(p.id)))}
                onChanged={onChanged}
              />
            );
          })}
        </tbody>
      </table>
    </div>
  );
}

function ParticipantRow({
  ctx,
  studyId,
  p,
  url,
  qrOpen,
  onCopy,
  onToggleQr,
  onChanged,
}: {
  ctx: AdminContext;
  studyId: string;
  p: ParticipantProgress;
  /** The participant's link, on this dashboard's origin. */
  url: string;
  qrOpen: boolean;
  onCopy: () => void;
  onToggleQr: () => void;
  onChanged: () => void;
}) {
  return (
    <tr
      data-testid="participant-row"
      data-participant-id={p.id}
      data-label={p.label}
      data-kind={kindOf(p)}
      data-excluded={p.excluded_at ? "true" : "false"}
    >
      <th scope="row">
        {p.label}
        {kindOf(p) !== "real" && (
          <div>
            <span className="flag" data-testid="participant-kind">
              {kindOf(p)}
            </span>
          </div>
        )}
        {p.excluded_at && (
          <div className="hint" data-testid="participant-excluded">
            <span className="flag">excluded</span> {p.exclusion_reason}
          </div>
        )}
      </th>
      <td className="link-cell">
        <a href={url} target="_blank" rel="noreferrer" data-testid="participant-link">
          {url}
        </a>
        <div className="row-buttons">
          <button
            type="button"
            className="small"
            onClick={onCopy}
            aria-label={`Copy the link for ${p.label}`}
          >
            Copy
          </button>
          <button
            type="button"
            className="small secondary"
            aria-expanded={qrOpen}
            aria-label={`QR code for ${p.label}`}
            onClick={onToggleQr}
          >
            QR
          </button>
        </div>
        {qrOpen && <QrCode text={url} label={`Link for ${p.label}`} />}
      </td>
      <td>
        {formatConditionOrder(p.condition_order).map((line, i) => (
          <div key={i} className="condition-line">
            {line}
          </div>
        ))}
      </td>
      <td data-testid="participant-source">
        {formatSource(p.source)}
        {p.external_id && (
          <div className="hint" data-testid="participant-external-id">
            <code>{p.external_id}</code>
          </div>
        )}
      </td>
      <td data-testid="participant-progress">
        {formatProgress(p)}
        {p.n_trials > 0 && (
          <div className="hint">
            {p.trials_completed} of {p.n_trials} trials done
          </div>
        )}
      </td>
      <td data-testid="participant-outcome" data-outcome={p.outcome ?? ""}>
        {formatOutcome(p.outcome)}
      </td>
      <td data-testid="participant-flags">
        {p.quality_flags.length === 0 ? (
          <span className="hint">none</span>
        ) : (
          p.quality_flags.map((f) => (
            <span key={f} className="flag">
              {f}
            </span>
          ))
        )}
      </td>
      <td title={formatTime(p.last_seen_at)}>{formatAgo(p.last_seen_at)}</td>
      <td>
        <a
          href={`/admin/studies/${studyId}/participants/${p.id}`}
          onClick={(e) => {
            e.preventDefault();
            ctx.navigate({
              name: "participant",
              study_id: studyId,
              participant_id: String(p.id),
            });
          }}
        >
          Timeline
        </a>
      </td>
      <td>
        <ParticipantActions ctx={ctx} studyId={studyId} participant={p} onChanged={onChanged} />
      </td>
    </tr>
  );
}

/** Add participants: a number of them, or one per label (an existing label returns that one). */
function AddParticipants({
  ctx,
  studyId,
  archived,
  onAdded,
}: {
  ctx: AdminContext;
  studyId: string;
  archived: boolean;
  onAdded: () => void;
}) {
  const announce = useAnnounce();
  const [count, setCount] = useState(1);
  const [labels, setLabels] = useState("");
  const { run, error, setError } = useApi(ctx);
  const [busy, setBusy] = useState(false);

  const add = async (): Promise<void> => {
    const labelList = labels
      .split(/[\n,]/)
      .map((l) => l.trim())
      .filter(Boolean);
    const n = labelList.length > 0 ? labelList.length : count;
    if (!Number.isInteger(n) || n < 1 || n > 500) {
      setError({ message: "Add between 1 and 500 participants at a time.", problems: [] });
      return;
    }
    setBusy(true);
    setError(null);
    const added = await run((api) =>
      api.addParticipants(
        studyId,
        labelList.length > 0 ? { count: n, labels: labelList } : { count: n },
      ),
    );
    setBusy(false);
    if (!added) return;
    announce(`${added.length} participant${added.length === 1 ? "" : "s"} ready.`);
    setLabels("");
    onAdded();
  };

  return (
    <form
      className="add-participants"
      onSubmit={(e) => {
        e.preventDefault();
        void add();
      }}
    >
      <h3>Add participants</h3>
      <div className="field inline">
        <label htmlFor="add-count">How many</label>
        <input
          id="add-count"
          type="number"
          min={1}
          max={500}
          value={count}
          onChange={(e) => setCount(Number(e.target.value))}
          data-testid="add-count"
          disabled={labels.trim() !== ""}
        />
      </div>
      <div className="field">
        <label htmlFor="add-labels">
          Or their labels (one per line or comma-separated; an existing label returns that
          participant)
        </label>
        <textarea
          id="add-labels"
          rows={2}
          value={labels}
          onChange={(e) => setLabels(e.target.value)}
          data-testid="add-labels"
        />
      </div>
      {error && (
        <p className="error" role="alert">
          {error.message}
        </p>
      )}
      <button
        type="submit"
        className="primary"
        disabled={busy || archived}
        data-testid="add-participants"
      >
        {busy ? "Adding…" : "Add"}
      </button>
    </form>
  );
}

/** The withdrawals recorded for the study (who, when, by whom); the data themselves are gone. */
function Withdrawals({
  ctx,
  studyId,
  count,
}: {
  ctx: AdminContext;
  studyId: string;
  count: number;
}) {
  // `count` is in the dependencies only to load again when the number of participants
  // changes (a withdrawal lowers it).
  const load = useCallback<ApiCall<WithdrawalOut[]>>(
    (api) => api.withdrawals(studyId),
    [studyId, count],
  );
  const { data } = usePolling(ctx, load, 60_000);
  if (!data || data.length === 0) return null;
  return (
    <details className="withdrawals" data-testid="withdrawals">
      <summary>Withdrawn participants ({data.length})</summary>
      <ul>
        {data.map((w) => (
          <li key={w.participant_id} data-testid="withdrawal">
            <strong>{w.participant_label}</strong> — withdrawn {formatTime(w.withdrawn_at)} by{" "}
            {w.withdrawn_by}
            {w.reason ? ` (${w.reason})` : ""};{" "}
            {Object.values(w.rows_deleted).reduce((a, b) => a + b, 0)} rows deleted.
          </li>
        ))}
      </ul>
    </details>
  );
}
