/**
 * One study: participants (links, condition order, live progress), adding
 * participants, the live plots, exports and the domain inspectors. Its
 * analysis is the other tab (AnalysisScreen); its participants' part is
 * ParticipantsSection.
 */
import { useCallback, useEffect, useState } from "react";
import {
  type DomainPublic,
  EXPORT_TABLES,
  type ExportTable,
  type StudyDetail,
  type StudySummary,
  type SummaryOptions,
} from "../api";
import { Confirm } from "../components/Confirm";
import { BarChart, type BarGroup, LineChart, hasMean } from "../components/charts";
import { useAnnounce } from "../components/LiveRegion";
import { type AdminContext, type ApiCall, type RequestError, useApi, usePolling } from "./context";
import { absoluteUrl, formatTime } from "./format";
import { Breadcrumbs } from "./Breadcrumbs";
import { saveBlob } from "./download";
import { OnlineSection } from "./OnlineSection";
import { ParticipantsSection } from "./ParticipantsSection";
import { StudyTabs } from "./StudyTabs";

export function StudyScreen({ ctx, studyId }: { ctx: AdminContext; studyId: string }) {
  const [whose, setWhose] = useState<SummaryOptions>({ participants: "real" });
  const loadStudy = useCallback<ApiCall<StudyDetail>>((api) => api.study(studyId), [studyId]);
  const loadSummary = useCallback<ApiCall<StudySummary>>(
    (api) => api.summary(studyId, whose),
    [studyId, whose],
  );
  const study = usePolling(ctx, loadStudy, 5_000);
  const summary = usePolling(ctx, loadSummary, 10_000);
  const studyName = study.data?.name;
  useEffect(() => {
    if (studyName) document.title = `${studyName} · PrefLab dashboard`;
  }, [studyName]);
  const { run: listDomains, error: domainsError } = useApi(ctx);
  const [domains, setDomains] = useState<DomainPublic[] | null>(null);

  useEffect(() => {
    // Without the list, the study's domains are shown by name only.
    void listDomains((api) => api.domains()).then((list) => setDomains(list ?? []));
  }, [listDomains]);

  const s = study.data;
  if (!s) {
    return (
      <main className="page wide" data-step="admin-study">
        <h1>Study {studyId}</h1>
        {study.error ? (
          <p className="error" role="alert">
            The study could not be loaded: {study.error}
          </p>
        ) : (
          <p aria-busy="true">Loading…</p>
        )}
      </main>
    );
  }

  const studyDomains = Object.keys(s.domains);
  return (
    <main className="page wide" data-step="admin-study" data-study-id={s.id}>
      <Breadcrumbs ctx={ctx} trail={[[{ name: "studies" }, "Studies"]]} here={s.name} />
      <h1>{s.name}</h1>
      <StudyTabs ctx={ctx} studyId={studyId} current="study" />
      <p className="meta">
        Protocol <code>{s.protocol_name}</code> · created {formatTime(s.created_at)}
        {study.updatedAt && <> · updated {study.updatedAt.toLocaleTimeString()}</>}
      </p>
      {study.error && (
        <p className="error" role="alert">
          Live updates failed: {study.error}
        </p>
      )}

      {s.archived_at && (
        <p className="banner archived" role="status" data-testid="archived-banner">
          Archived {formatTime(s.archived_at)}: read-only. Nobody new can join and sessions cannot
          go on; exports, analyses and withdrawals still work.
        </p>
      )}

      <StudyActions
        ctx={ctx}
        study={s}
        onChanged={() => {
          study.reload();
          summary.reload();
        }}
      />

      <OnlineSection ctx={ctx} study={s} onChanged={study.reload} />

      <ParticipantsSection
        ctx={ctx}
        studyId={studyId}
        participants={s.participants}
        archived={s.archived_at !== null}
        onChanged={() => {
          study.reload();
          summary.reload();
        }}
      />

      <section className="card" aria-labelledby="plots-title">
        <h2 id="plots-title">Results so far</h2>
        <SummaryFilter value={whose} onChange={setWhose} />
        {summary.error && (
          <p className="error" role="alert">
            The summary could not be loaded: {summary.error}
          </p>
        )}
        {summary.data ? (
          <SummaryPlots summary={summary.data} />
        ) : (
          !summary.error && <p aria-busy="true">Loading…</p>
        )}
      </section>

      <ExportSection ctx={ctx} studyId={studyId} />

      <DomainsSection domains={domains} names={studyDomains} error={domainsError} />
    </main>
  );
}

/** The port `preflab inspect` listens on by default. */
const INSPECTOR_PORT = 8080;

/**
 * Each domain of the study, with a link to its 3-D inspector (viser). The
 * inspector is its own process (`preflab inspect DOMAIN`), so the link says
 * how to start it; synthetic domains have no robot to show.
 */
function DomainsSection({
  domains,
  names,
  error,
}: {
  domains: DomainPublic[] | null;
  names: string[];
  error: RequestError | null;
}) {
  const inspector = `http://${window.location.hostname || "127.0.0.1"}:${INSPECTOR_PORT}/`;
  return (
    <section className="card" aria-labelledby="domains-title">
      <h2 id="domains-title">Domains</h2>
      {error && <p className="hint">The domains' details could not be loaded: {error.message}</p>}
      <ul className="domain-list">
        {names.map((name) => {
          const d = domains?.find((x) => x.name === name);
          return (
            <li key={name} data-testid="domain" data-domain={name}>
              <strong>{name}</strong>
              {d && (
                <>
                  {d.synthetic ? " (synthetic)" : ""} — {d.n_items} items, {d.dim}-D features
                  {d.variants.length > 0 ? `, variants ${d.variants.join(", ")}` : ""}.
                  {d.description && <span className="hint"> {d.description}</span>}
                </>
              )}
              <div>
                {d?.synthetic ? (
                  <span className="hint">No 3-D inspector: a synthetic domain has no robot.</span>
                ) : (
                  <>
                    <a
                      href={inspector}
                      target="_blank"
                      rel="noreferrer"
                      data-testid="inspector-link"
                    >
                      Open the 3-D inspector
                    </a>{" "}
                    <span className="hint">
                      (start it first with <code>preflab inspect {name}</code>)
                    </span>
                  </>
                )}
              </div>
            </li>
          );
        })}
      </ul>
    </section>
  );
}

const WHOSE: Array<{ value: NonNullable<SummaryOptions["participants"]>; label: string }> = [
  { value: "real", label: "Real participants" },
  { value: "simulated", label: "Simulated (pilots, load tests)" },
  { value: "all", label: "Real and simulated" },
];

/** Whose data the plots show: real participants unless the researcher chooses otherwise. */
function SummaryFilter({
  value,
  onChange,
}: {
  value: SummaryOptions;
  onChange: (next: SummaryOptions) => void;
}) {
  return (
    <fieldset className="inline-radios summary-filter" data-testid="summary-filter">
      <legend>Showing</legend>
      {WHOSE.map((w) => (
        <label key={w.value}>
          <input
            type="radio"
            name="summary-whose"
            value={w.value}
            checked={(value.participants ?? "all") === w.value}
            onChange={() => onChange({ ...value, participants: w.value })}
            data-testid={`summary-${w.value}`}
          />{" "}
          {w.label}
        </label>
      ))}
      <label>
        <input
          type="checkbox"
          checked={value.include_excluded ?? false}
          onChange={(e) => onChange({ ...value, include_excluded: e.target.checked })}
          data-testid="summary-include-excluded"
        />{" "}
        with excluded participants
      </label>
      <span className="hint"> Previews are never results.</span>
    </fieldset>
  );
}

/**
 * Things done to the study as a whole: try it as a participant (a preview
 * that never counts) and archive it (read-only) or bring it back. Opening,
 * pausing and closing the public link are in the link's own section.
 */
function StudyActions({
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
  const [busy, setBusy] = useState<"preview" | "archive" | null>(null);
  const [preview, setPreview] = useState<string | null>(null);
  const [askArchive, setAskArchive] = useState(false);
  const studyId = String(study.id);

  const tryIt = async (): Promise<void> => {
    setBusy("preview");
    const made = await run((api) => api.preview(studyId));
    setBusy(null);
    if (!made) return;
    const url = absoluteUrl(made.url, window.location.origin);
    setPreview(url);
    window.open(url, "_blank", "noopener");
    announce(`Preview ${made.label} opened in a new tab.`);
    onChanged();
  };

  const archive = async (archived: boolean): Promise<void> => {
    setBusy("archive");
    setAskArchive(false);
    const done = await run((api) => api.archive(studyId, archived));
    setBusy(null);
    if (!done) return;
    announce(archived ? "The study is archived." : "The study is back in use.");
    onChanged();
  };

  return (
    <section className="card" aria-labelledby="study-actions-title" data-testid="study-actions">
      <h2 id="study-actions-title">Try, pause, archive</h2>
      <div className="row-buttons">
        <button
          type="button"
          className="primary"
          data-testid="preview-study"
          disabled={busy !== null || study.archived_at !== null}
          onClick={() => void tryIt()}
        >
          {busy === "preview" ? "Opening…" : "Try it as a participant (preview)"}
        </button>
        {study.archived_at ? (
          <button
            type="button"
            className="secondary"
            data-testid="unarchive-study"
            disabled={busy !== null}
            onClick={() => void archive(false)}
          >
            Bring the study back
          </button>
        ) : (
          <button
            type="button"
            className="secondary"
            data-testid="archive-study"
            disabled={busy !== null}
            onClick={() => setAskArchive(true)}
          >
            Archive…
          </button>
        )}
      </div>
      <p className="hint">
        A preview runs the study exactly as a participant sees it; it holds no place in the balance
        and is left out of exports, plots and analyses unless asked for. To stop new people joining
        through the public link, use Pause or Close below.
      </p>
      {preview && (
        <p className="link-cell" data-testid="preview-link">
          Preview link:{" "}
          <a href={preview} target="_blank" rel="noreferrer">
            {preview}
          </a>
        </p>
      )}
      {askArchive && (
        <Confirm
          id="archive-question"
          question="Archive this study?"
          backLabel="Keep it running"
          onBack={() => setAskArchive(false)}
          confirmLabel="Archive"
          confirmTestId="archive-confirm"
          disabled={busy !== null}
          onConfirm={() => void archive(true)}
        >
          It becomes read-only: no new participants, and sessions under way cannot go on. Data,
          exports and withdrawals stay; it can be brought back.
        </Confirm>
      )}
      {error && (
        <p className="error" role="alert">
          {error.message}
        </p>
      )}
    </section>
  );
}

function SummaryPlots({ summary }: { summary: StudySummary }) {
  const algorithms = summary.algorithms.map((a) => a.algorithm);
  const rewardSeries = summary.algorithms.map((a) => ({
    name: a.algorithm,
    points: a.reward_by_iteration
      .filter(hasMean)
      .map((p) => ({ x: p.iteration + 1, mean: p.mean, se: p.se, n: p.n })),
  }));
  const constructs = [
    ...new Set(summary.algorithms.flatMap((a) => a.likert.map((l) => l.construct))),
  ];
  const questionnaireGroups: BarGroup[] = constructs.map((c) => ({
    name: c,
    values: Object.fromEntries(
      summary.algorithms.map((a) => {
        const score = a.likert.find((l) => l.construct === c);
        return [a.algorithm, hasMean(score) ? score : undefined];
      }),
    ),
  }));
  const rankGroups: BarGroup[] = [
    {
      name: "mean block rank",
      values: Object.fromEntries(
        summary.algorithms.map((a) => [
          a.algorithm,
          hasMean(a.block_rank) ? a.block_rank : undefined,
        ]),
      ),
    },
  ];
  return (
    <>
      <p className="meta" data-testid="summary-counts">
        {summary.n_participants} participants, {summary.n_completed} completed
        {summary.n_excluded > 0 &&
          (summary.include_excluded
            ? ` (${summary.n_excluded} excluded from analysis, shown here)`
            : ` (${summary.n_excluded} excluded from analysis, left out)`)}
        .{" "}
        {summary.algorithms
          .map(
            (a) =>
              `${a.algorithm}: ${a.n_trials_finished} of ${a.n_trials_started} trials finished`,
          )
          .join("; ")}
        .
      </p>
      <div className="plots">
        <LineChart
          title="Estimated reward of the shown queries, by query (mean ± SE over participants)"
          series={rewardSeries}
          xLabel="query (1 = iteration 0 in the export)"
          yLabel="estimated reward"
          testId="plot-reward"
        />
        <BarChart
          title="Questionnaire constructs (mean ± SE over participants)"
          groups={questionnaireGroups}
          seriesNames={algorithms}
          yLabel="score"
          yRange={summary.scale ?? undefined}
          testId="plot-questionnaire"
        />
        <BarChart
          title="End-of-block rank (mean ± SE)"
          groups={rankGroups}
          seriesNames={algorithms}
          yLabel="rank"
          testId="plot-block-rank"
        />
      </div>
      <p className="hint">
        {summary.reward_definition} {summary.block_rank_coding}
      </p>
    </>
  );
}

function ExportSection({ ctx, studyId }: { ctx: AdminContext; studyId: string }) {
  const announce = useAnnounce();
  const { run, error, setError } = useApi(ctx);
  const [busy, setBusy] = useState<string | null>(null);

  const download = async (table: ExportTable | "zip"): Promise<void> => {
    setBusy(table);
    setError(null);
    const blob = await run((api) => api.download(studyId, table));
    setBusy(null);
    if (!blob) return;
    const name = table === "zip" ? `study-${studyId}.zip` : `study-${studyId}-${table}.csv`;
    saveBlob(blob, name);
    announce(`Downloading ${name}.`);
  };

  return (
    <section className="card" aria-labelledby="export-title">
      <h2 id="export-title">Export</h2>
      <p>
        <button
          type="button"
          className="primary"
          data-testid="export-zip"
          disabled={busy !== null}
          onClick={() => void download("zip")}
        >
          {busy === "zip"
            ? "Preparing…"
            : "Everything (zip: all tables, data dictionary, protocol)"}
        </button>
      </p>
      <ul className="export-list">
        {EXPORT_TABLES.map((t) => (
          <li key={t}>
            <button
              type="button"
              className="secondary small"
              data-testid={`export-${t}`}
              disabled={busy !== null}
              onClick={() => void download(t)}
            >
              {t}.csv
            </button>
          </li>
        ))}
      </ul>
      {error && (
        <p className="error" role="alert">
          The export failed: {error.message}
        </p>
      )}
    </section>
  );
}
