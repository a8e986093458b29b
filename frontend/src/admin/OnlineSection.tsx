/**
 * The study's public link for panels (Prolific and others): the URL to give
 * them, with a copy button and a QR code; whether the link takes new people
 * (Open / Pause / Close); and how the places are spread over the condition
 * orders (completed, active, dropped).
 */
import { useState } from "react";
import type { Enrolment, EnrolmentStatus, StudyDetail } from "../api";
import { useAnnounce } from "../components/LiveRegion";
import { type AdminContext, useApi } from "./context";
import { formatConditionKey } from "./format";
import { QrCode } from "./QrCode";

const STATUS_ACTIONS: Array<{ status: EnrolmentStatus; label: string; what: string }> = [
  { status: "open", label: "Open", what: "takes new participants" },
  { status: "paused", label: "Pause", what: "takes nobody new for now" },
  { status: "closed", label: "Close", what: "takes nobody new" },
];

export function OnlineSection({
  ctx,
  study,
  onChanged,
}: {
  ctx: AdminContext;
  study: StudyDetail;
  onChanged: () => void;
}) {
  const announce = useAnnounce();
  const { run, error } = useApi(ctx);
  const [busy, setBusy] = useState<EnrolmentStatus | null>(null);
  const [showQr, setShowQr] = useState(false);
  // Our last change's answer, until the next poll of the study (which includes it) arrives.
  const [changed, setChanged] = useState<{ answer: Enrolment; basis: StudyDetail } | null>(null);
  const shown = changed && changed.basis === study ? changed.answer : study.enrolment;

  const copy = async (): Promise<void> => {
    try {
      await navigator.clipboard.writeText(study.join_url);
      announce("Public study link copied.");
    } catch {
      announce("Copying is blocked here; select the link and copy it by hand.", "assertive");
    }
  };

  const change = async (status: EnrolmentStatus): Promise<void> => {
    setBusy(status);
    const answer = await run((api) => api.setEnrolment(String(study.id), status));
    if (answer) {
      setChanged({ answer, basis: study });
      announce(
        answer.accepting
          ? "Enrolment is open: the link takes new participants."
          : `The link takes no new participants: ${answer.reason ?? answer.status}.`,
      );
      onChanged();
    }
    setBusy(null);
  };

  const caps = [
    shown.total_cap !== null ? `at most ${shown.total_cap} in the study` : null,
    shown.per_condition_cap !== null
      ? `at most ${shown.per_condition_cap} per condition order`
      : null,
  ].filter(Boolean);

  return (
    <section className="card" aria-labelledby="online-title" data-testid="online-section">
      <h2 id="online-title">Public study link</h2>
      <p>
        Give this link to a panel (on Prolific, as the study URL with its URL parameters on):
        everyone opens the same link, and each visit enrols a new participant, or brings back the
        one with the same panel id.
      </p>
      <p className="link-cell">
        <a href={study.join_url} target="_blank" rel="noreferrer" data-testid="join-url">
          {study.join_url}
        </a>
      </p>
      <div className="row-buttons">
        <button type="button" className="small" onClick={() => void copy()}>
          Copy the link
        </button>
        <button
          type="button"
          className="small secondary"
          aria-expanded={showQr}
          onClick={() => setShowQr((v) => !v)}
        >
          QR code
        </button>
      </div>
      {showQr && <QrCode text={study.join_url} label="Public study link" />}

      <h3>Enrolment</h3>
      <p data-testid="enrolment-status" data-status={shown.status} data-accepting={shown.accepting}>
        <strong className={shown.accepting ? "status-good" : "status-bad"}>
          {shown.accepting ? "Taking new participants" : "Not taking new participants"}
        </strong>
        {!shown.accepting && shown.reason && <> — {shown.reason}</>}.{" "}
        <span className="hint">
          {shown.held} real participant{shown.held === 1 ? "" : "s"} completed or under way
          {caps.length > 0 && ` (${caps.join(", ")})`}.
        </span>
      </p>
      <div className="row-buttons" role="group" aria-label="Enrolment">
        {STATUS_ACTIONS.map((a) => (
          <button
            key={a.status}
            type="button"
            className={`small${shown.status === a.status ? " primary" : " secondary"}`}
            aria-pressed={shown.status === a.status}
            disabled={busy !== null}
            title={`The link ${a.what}`}
            data-testid={`enrolment-${a.status}`}
            onClick={() => void change(a.status)}
          >
            {busy === a.status ? "…" : a.label}
          </button>
        ))}
      </div>
      {error && (
        <p className="error" role="alert">
          The enrolment could not be changed: {error.message}
        </p>
      )}

      <h3>Balance of condition orders</h3>
      <p className="hint">
        A new participant gets the order with the fewest completed or active participants; declined,
        screened-out and timed-out ones give their place back. Completed, active and dropped count
        real participants only; assigned counts every participant given the order (pilots too, the
        researcher's previews never).
      </p>
      <div className="table-scroll">
        <table className="data-table" data-testid="balance-table">
          <thead>
            <tr>
              <th scope="col">Condition order</th>
              <th scope="col">Assigned (all)</th>
              <th scope="col">Completed</th>
              <th scope="col">Active</th>
              <th scope="col">Dropped</th>
            </tr>
          </thead>
          <tbody>
            {study.conditions.map((c) => (
              <tr key={c.key} data-testid="balance-row" data-condition-key={c.key}>
                <th scope="row">
                  {c.index !== null && <span className="hint">#{c.index + 1} </span>}
                  {formatConditionKey(c.key).map((line, i) => (
                    <div key={i} className="condition-line">
                      {line}
                    </div>
                  ))}
                </th>
                <td data-col="participants">{c.participants}</td>
                <td data-col="completed">{c.completed}</td>
                <td data-col="active">{c.active}</td>
                <td data-col="dropped">{c.dropped}</td>
              </tr>
            ))}
          </tbody>
        </table>
      </div>
    </section>
  );
}
