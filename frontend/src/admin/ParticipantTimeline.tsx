/** One participant's time-ordered events: rankings, plays, favorites, predicted-best views. */
import { useCallback, useMemo, useState } from "react";
import type { Timeline, TimelineEvent } from "../api";
import { Breadcrumbs } from "./Breadcrumbs";
import { type AdminContext, type ApiCall, usePolling } from "./context";
import { formatTime } from "./format";

const KIND_NAMES: Record<string, string> = {
  created: "Created",
  consent: "Consent",
  instructions_done: "Read the instructions",
  trial_started: "Trial started",
  query_shown: "Query shown",
  ranking: "Ranking",
  play: "Play",
  favorite: "Favorite",
  predicted_best: "Predicted best",
  trial_finished: "Trial finished",
  questionnaire: "Questionnaire",
  block_ranking: "Block ranking",
  completed: "Completed",
};

export function kindName(kind: string): string {
  return KIND_NAMES[kind] ?? kind.replace(/_/g, " ");
}

function describeValue(v: unknown): string {
  if (v === null || v === undefined) return "–";
  if (Array.isArray(v)) return v.map(describeValue).join(" > ");
  if (typeof v === "object") {
    const o = v as Record<string, unknown>;
    // Shown items read best as their dataset row.
    if (typeof o.trajectory_id === "number") return `#${o.trajectory_id}`;
    return JSON.stringify(v);
  }
  return String(v);
}

/**
 * The data of an event as short "key: value" text. Lists are joined by " > "
 * (rankings read most preferred first); items show as their trajectory id.
 */
export function describeDetail(detail: Record<string, unknown> | null | undefined): string {
  if (!detail) return "";
  return Object.entries(detail)
    .filter(([, v]) => v !== null && v !== undefined && v !== "")
    .map(([k, v]) => `${k.replace(/_/g, " ")}: ${describeValue(v)}`)
    .join("; ");
}

/** Clock time with seconds; the date is in the cell's title. */
export function clockTime(iso: string): string {
  const d = new Date(iso);
  return Number.isNaN(d.getTime())
    ? iso
    : d.toLocaleTimeString(undefined, { hour: "2-digit", minute: "2-digit", second: "2-digit" });
}

export function ParticipantTimeline({
  ctx,
  studyId,
  participantId,
}: {
  ctx: AdminContext;
  studyId: string;
  participantId: string;
}) {
  const load = useCallback<ApiCall<Timeline>>(
    (api) => api.timeline(studyId, participantId),
    [studyId, participantId],
  );
  const { data, error } = usePolling(ctx, load, 5_000);
  const [filter, setFilter] = useState<string>("all");
  const events: TimelineEvent[] = useMemo(() => data?.events ?? [], [data]);
  const kinds = useMemo(() => [...new Set(events.map((e) => e.kind))].sort(), [events]);
  const shown = filter === "all" ? events : events.filter((e) => e.kind === filter);

  return (
    <main className="page wide" data-step="admin-timeline">
      <Breadcrumbs
        ctx={ctx}
        trail={[
          [{ name: "studies" }, "Studies"],
          [{ name: "study", study_id: studyId }, `Study ${studyId}`],
        ]}
        here={`Participant ${data?.label ?? participantId}`}
      />
      <h1>Timeline of participant {data?.label ?? participantId}</h1>
      {error && (
        <p className="error" role="alert">
          The timeline could not be loaded: {error}
        </p>
      )}
      {data && (
        <>
          <div className="field inline">
            <label htmlFor="kind-filter">Show</label>
            <select id="kind-filter" value={filter} onChange={(e) => setFilter(e.target.value)}>
              <option value="all">all events ({events.length})</option>
              {kinds.map((k) => (
                <option key={k} value={k}>
                  {kindName(k)} ({events.filter((e) => e.kind === k).length})
                </option>
              ))}
            </select>
          </div>
          <p className="meta">
            Now at step <strong>{data.step}</strong> · condition order{" "}
            <code>{data.condition_key}</code>
          </p>
          <EventStrip events={events} />
          <table className="data-table" data-testid="timeline-table">
            <thead>
              <tr>
                <th scope="col">Time</th>
                <th scope="col">Event</th>
                <th scope="col">Block</th>
                <th scope="col">Trial</th>
                <th scope="col" title="query 1 is iteration 0 in the export">
                  Query
                </th>
                <th scope="col">Detail</th>
              </tr>
            </thead>
            <tbody>
              {shown.map((e, i) => (
                <tr key={i} data-kind={e.kind}>
                  <td title={formatTime(e.at)} className="nowrap">
                    {clockTime(e.at)}
                  </td>
                  <td>{kindName(e.kind)}</td>
                  <td>{e.block_name ?? "–"}</td>
                  <td>
                    {e.trial_label ?? "–"}
                    {e.algorithm && (
                      <span className="hint">
                        {" "}
                        ({e.algorithm}
                        {e.variant ? ` × ${e.variant}` : ""})
                      </span>
                    )}
                  </td>
                  <td>{e.iteration === null ? "–" : e.iteration + 1}</td>
                  <td>{describeDetail(e.data)}</td>
                </tr>
              ))}
            </tbody>
          </table>
        </>
      )}
    </main>
  );
}

const STRIP_COLORS: Record<string, string> = {
  ranking: "#0072B2",
  play: "#999999",
  favorite: "#E69F00",
  predicted_best: "#009E73",
};

/** Events on a time axis, one lane per kind, so the rhythm of a session shows at a glance. */
function EventStrip({ events }: { events: TimelineEvent[] }) {
  const times = events.map((e) => new Date(e.at).getTime()).filter((t) => Number.isFinite(t));
  if (times.length < 2) return null;
  const t0 = Math.min(...times);
  const t1 = Math.max(...times);
  const lanes = ["ranking", "play", "favorite", "predicted_best"];
  const W = 760;
  const laneH = 22;
  const left = 110;
  const x = (t: number): number => left + ((t - t0) / Math.max(1, t1 - t0)) * (W - left - 10);
  return (
    <figure className="chart strip">
      <figcaption>
        Session from {new Date(t0).toLocaleTimeString()} to {new Date(t1).toLocaleTimeString()} (
        {Math.round((t1 - t0) / 60000)} min)
      </figcaption>
      <svg
        viewBox={`0 0 ${W} ${laneH * lanes.length + 8}`}
        role="img"
        aria-label="Events over time; the table below lists them"
      >
        {lanes.map((lane, i) => (
          <g key={lane}>
            <text x={0} y={i * laneH + 16} className="tick">
              {kindName(lane)}
            </text>
            <line x1={left} x2={W - 10} y1={i * laneH + 12} y2={i * laneH + 12} className="grid" />
            {events
              .filter((e) => e.kind === lane)
              .map((e, j) => (
                <rect
                  key={j}
                  x={x(new Date(e.at).getTime()) - 1.5}
                  y={i * laneH + 4}
                  width={3}
                  height={16}
                  fill={STRIP_COLORS[lane]}
                />
              ))}
          </g>
        ))}
      </svg>
    </figure>
  );
}
