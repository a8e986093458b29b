/**
 * A study's analysis, live: the paper's RQ3 statistics of the data so far
 * (the document `preflab analyze` writes to analysis.json, served by
 * GET /api/v1/studies/{id}/analysis), refreshed while the study runs, with
 * the report to download. docs/analysis.md defines every number.
 */
import { useCallback, useState } from "react";
import type { AnalysisOptions, Correction, StudyAnalysis } from "../api";
import { BarChart, type BarGroup } from "../components/charts";
import { useAnnounce } from "../components/LiveRegion";
import {
  allComparisons,
  exclusionCounts,
  formatInterval,
  formatNumber,
  formatP,
  measureName,
} from "./analysisFormat";
import { Breadcrumbs } from "./Breadcrumbs";
import { type AdminContext, type ApiCall, useApi, usePolling } from "./context";
import { saveBlob } from "./download";
import { StudyTabs } from "./StudyTabs";

const CORRECTIONS: Correction[] = ["holm", "bonferroni", "fdr_bh", "none"];
const REFRESH_MS = 15_000;

export function AnalysisScreen({ ctx, studyId }: { ctx: AdminContext; studyId: string }) {
  const [options, setOptions] = useState<AnalysisOptions>({});
  const load = useCallback<ApiCall<StudyAnalysis>>(
    (api) => api.analysis(studyId, options),
    [studyId, options],
  );
  const analysis = usePolling(ctx, load, REFRESH_MS);
  const a = analysis.data;

  return (
    <main className="page wide" data-step="admin-analysis" data-study-id={studyId}>
      <Breadcrumbs
        ctx={ctx}
        trail={[
          [{ name: "studies" }, "Studies"],
          [{ name: "study", study_id: studyId }, a?.study.name ?? `Study ${studyId}`],
        ]}
        here="Analysis"
      />
      <h1>{a?.study.name ?? `Study ${studyId}`}: analysis</h1>
      <StudyTabs ctx={ctx} studyId={studyId} current="analysis" />
      {analysis.error && (
        <p className="error" role="alert">
          The analysis could not be loaded: {analysis.error}
        </p>
      )}
      {!a && !analysis.error && <p aria-busy="true">Analysing…</p>}
      {a && (
        <>
          <p className="meta">
            Protocol <code>{a.study.protocol_name}</code> · analysis schema {a.schema_version}
            {analysis.updatedAt && <> · updated {analysis.updatedAt.toLocaleTimeString()}</>}
          </p>
          <Notes analysis={a} />
          <OptionsForm analysis={a} options={options} onChange={setOptions} />
          <DownloadSection ctx={ctx} studyId={studyId} options={options} analysis={a} />
          <ParticipantsCard analysis={a} />
          <ScalesCard analysis={a} />
          <MeansCard analysis={a} />
          <ComparisonsCard analysis={a} />
          <OmnibusCard analysis={a} />
        </>
      )}
    </main>
  );
}

function Notes({ analysis }: { analysis: StudyAnalysis }) {
  const interim = analysis.n.in_progress > 0;
  return (
    <>
      {interim && (
        <p className="warning" role="status" data-testid="interim-warning">
          <strong>Interim look.</strong> {analysis.n.in_progress} participant(s) have not finished.
          Looking at the tests again and again while a study runs, and stopping when they come out
          significant, inflates the chance of a false positive well beyond α; fix the sample size in
          advance (<code>preflab plan</code>) and test once at the end.
        </p>
      )}
      {analysis.notes
        .filter((note) => !interim || !note.includes("interim look"))
        .map((note) => (
          <p className="hint" key={note}>
            {note}
          </p>
        ))}
    </>
  );
}

function OptionsForm({
  analysis,
  options,
  onChange,
}: {
  analysis: StudyAnalysis;
  options: AnalysisOptions;
  onChange: (options: AnalysisOptions) => void;
}) {
  const s = analysis.settings;
  // The controls show the researcher's choice at once; the document follows on its next load.
  const simulated = options.include_simulated ?? s.include_simulated;
  const incomplete = options.include_incomplete ?? s.include_incomplete;
  const correction = options.correction ?? s.correction;
  const updating =
    simulated !== s.include_simulated ||
    incomplete !== s.include_incomplete ||
    correction !== s.correction;
  return (
    <section className="card" aria-labelledby="analysis-options-title">
      <h2 id="analysis-options-title">Who and how</h2>
      <p className="hint" aria-live="polite">
        {updating
          ? "Updating the analysis…"
          : "Unchanged choices follow the protocol's analysis section."}
      </p>
      <div className="analysis-options">
        <label>
          <input
            type="checkbox"
            data-testid="include-simulated"
            checked={simulated}
            onChange={(e) => onChange({ ...options, include_simulated: e.target.checked })}
          />{" "}
          Include simulated participants ({analysis.n.simulated})
        </label>
        <label>
          <input
            type="checkbox"
            data-testid="include-incomplete"
            checked={incomplete}
            onChange={(e) => onChange({ ...options, include_incomplete: e.target.checked })}
          />{" "}
          Include unfinished participants
        </label>
        <label>
          Correction{" "}
          <select
            data-testid="correction"
            value={correction}
            onChange={(e) => onChange({ ...options, correction: e.target.value as Correction })}
          >
            {CORRECTIONS.map((c) => (
              <option key={c} value={c}>
                {c === "none" ? "none (as the paper reported)" : c}
              </option>
            ))}
          </select>
        </label>
      </div>
    </section>
  );
}

function DownloadSection({
  ctx,
  studyId,
  options,
  analysis,
}: {
  ctx: AdminContext;
  studyId: string;
  options: AnalysisOptions;
  analysis: StudyAnalysis;
}) {
  const announce = useAnnounce();
  const { run, error } = useApi(ctx);
  const [busy, setBusy] = useState(false);
  const report = async (): Promise<void> => {
    setBusy(true);
    const blob = await run((api) => api.downloadAnalysis(studyId, options));
    setBusy(false);
    if (!blob) return;
    const name = `study-${studyId}-analysis.zip`;
    saveBlob(blob, name);
    announce(`Downloading ${name}.`);
  };
  const json = (): void => {
    const name = `study-${studyId}-analysis.json`;
    saveBlob(new Blob([JSON.stringify(analysis, null, 2)], { type: "application/json" }), name);
    announce(`Downloading ${name}.`);
  };
  return (
    <section className="card" aria-labelledby="analysis-download-title">
      <h2 id="analysis-download-title">Download</h2>
      <p className="row-buttons">
        <button
          type="button"
          className="primary"
          data-testid="analysis-zip"
          disabled={busy}
          onClick={() => void report()}
        >
          {busy ? "Preparing…" : "Report (zip: analysis.json, report.md, report.html, figures)"}
        </button>
        <button type="button" className="secondary" data-testid="analysis-json" onClick={json}>
          analysis.json
        </button>
      </p>
      {error && (
        <p className="error" role="alert">
          The report could not be made: {error.message}
        </p>
      )}
    </section>
  );
}

function ParticipantsCard({ analysis }: { analysis: StudyAnalysis }) {
  const n = analysis.n;
  const reasons = exclusionCounts(analysis);
  return (
    <section className="card" aria-labelledby="analysis-n-title">
      <h2 id="analysis-n-title">Participants</h2>
      <p data-testid="analysis-n">
        {n.enrolled} enrolled, {n.consented} consented ({n.declined} declined), {n.completed}{" "}
        completed, {n.in_progress} in progress; <strong>{n.analysed} analysed</strong>,{" "}
        {n.excluded.length} excluded
        {reasons.length > 0 && <> ({reasons.map(([r, c]) => `${r}: ${c}`).join("; ")})</>}.
      </p>
      {n.excluded.length > 0 && (
        <details>
          <summary>Who was excluded, and why</summary>
          <div className="table-scroll">
            <table className="data-table" data-testid="excluded-table">
              <thead>
                <tr>
                  <th scope="col">participant</th>
                  <th scope="col">label</th>
                  <th scope="col">why</th>
                </tr>
              </thead>
              <tbody>
                {n.excluded.map((e) => (
                  <tr key={e.participant_id}>
                    <td>{e.participant_id}</td>
                    <td>{e.label}</td>
                    <td>{e.reasons.join("; ")}</td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>
        </details>
      )}
    </section>
  );
}

function ScalesCard({ analysis }: { analysis: StudyAnalysis }) {
  const scales = Object.entries(analysis.scales);
  if (scales.length === 0) return null;
  return (
    <section className="card" aria-labelledby="analysis-scales-title">
      <h2 id="analysis-scales-title">Scales</h2>
      <div className="table-scroll">
        <table className="data-table" data-testid="scales-table">
          <thead>
            <tr>
              <th scope="col">scale</th>
              <th scope="col">block</th>
              <th scope="col">items</th>
              <th scope="col">responses</th>
              <th scope="col">Cronbach's α</th>
              <th scope="col">{Math.round(analysis.settings.confidence * 100)} % CI (Feldt)</th>
            </tr>
          </thead>
          <tbody>
            {scales.flatMap(([name, sc]) =>
              [["pooled", sc] as const, ...Object.entries(sc.per_block)].map(([unit, r]) => (
                <tr key={`${name}-${unit}`}>
                  <td>{name}</td>
                  <td>{unit}</td>
                  <td>
                    {sc.items
                      .map((i) => (sc.reverse_keyed.includes(i) ? `${i} (reversed)` : i))
                      .join(", ")}
                  </td>
                  <td>{r.n_responses}</td>
                  <td>{formatNumber(r.cronbach_alpha)}</td>
                  <td>{formatInterval(r.alpha_ci)}</td>
                </tr>
              )),
            )}
          </tbody>
        </table>
      </div>
    </section>
  );
}

function MeansCard({ analysis }: { analysis: StudyAnalysis }) {
  const algorithms = analysis.design.algorithms;
  const pooled = analysis.descriptives.filter((d) => d.block === "pooled");
  if (pooled.length === 0) return null;
  const groupsOf = (measures: string[]): BarGroup[] =>
    measures.map((m) => ({
      name: measureName(m),
      values: Object.fromEntries(
        pooled
          .filter((d) => d.measure === m && d.mean !== null)
          .map((d) => [d.algorithm, { mean: d.mean as number, se: d.se, n: d.n }]),
      ),
    }));
  const scaleNames = Object.keys(analysis.scales);
  const scale = analysis.design.scale;
  const maxRank = Math.max(...analysis.design.blocks.map((b) => b.algorithms.length)) - 1;
  return (
    <section className="card" aria-labelledby="analysis-means-title">
      <h2 id="analysis-means-title">Means by algorithm, pooled over blocks</h2>
      <div className="plots">
        {scaleNames.length > 0 && (
          <BarChart
            title="Scale scores (mean ± SE over participants)"
            groups={groupsOf(scaleNames)}
            seriesNames={algorithms}
            yLabel="score"
            yRange={scale ? { min: scale.min, max: scale.max } : undefined}
            testId="analysis-plot-scales"
          />
        )}
        {analysis.block_rank && (
          <BarChart
            title="End-of-block rank, 0 = lowest (mean ± SE)"
            groups={groupsOf(["block_rank"])}
            seriesNames={algorithms}
            yLabel="rank"
            yRange={{ min: 0, max: maxRank }}
            testId="analysis-plot-rank"
          />
        )}
      </div>
    </section>
  );
}

function ComparisonsCard({ analysis }: { analysis: StudyAnalysis }) {
  const rows = allComparisons(analysis);
  if (rows.length === 0) return null;
  const s = analysis.settings;
  return (
    <section className="card" aria-labelledby="analysis-pairs-title">
      <h2 id="analysis-pairs-title">Pairwise comparisons (Wilcoxon signed-rank)</h2>
      <div className="table-scroll">
        <table className="data-table" data-testid="comparisons-table">
          <thead>
            <tr>
              <th scope="col">measure</th>
              <th scope="col">block</th>
              <th scope="col">Alg. 1</th>
              <th scope="col">Alg. 2</th>
              <th scope="col">n</th>
              <th scope="col">mean 1</th>
              <th scope="col">mean 2</th>
              <th scope="col">W</th>
              <th scope="col">p</th>
              <th scope="col">p ({s.correction})</th>
              <th scope="col">Hedges' g</th>
            </tr>
          </thead>
          <tbody>
            {rows.map((c) => (
              <tr
                key={`${c.measure}-${c.block}-${c.a}-${c.b}`}
                data-measure={c.measure}
                data-block={c.block}
                data-pair={`${c.a}|${c.b}`}
                className={c.significant ? "significant" : undefined}
              >
                <td>{measureName(c.measure)}</td>
                <td>{c.block}</td>
                <td>{c.a}</td>
                <td>{c.b}</td>
                <td>{c.n}</td>
                <td>{formatNumber(c.mean_a)}</td>
                <td>{formatNumber(c.mean_b)}</td>
                <td>{formatNumber(c.W, 1)}</td>
                <td>{formatP(c.p)}</td>
                <td>
                  {formatP(c.p_adjusted)}
                  {c.significant ? " *" : ""}
                </td>
                <td>{formatNumber(c.hedges_g)}</td>
              </tr>
            ))}
          </tbody>
        </table>
      </div>
      <p className="hint">
        * p ({s.correction}) &lt; α = {s.alpha}, one family per measure and block. Zero differences:{" "}
        {s.zero_method}; p exact up to {s.wilcoxon_exact_max_n} non-zero differences. Hedges' g = J
        · (mean 1 − mean 2) / √((SD 1² + SD 2²) / 2), J = 1 − 3 / (8n − 9).
      </p>
    </section>
  );
}

function OmnibusCard({ analysis }: { analysis: StudyAnalysis }) {
  const rows = [...analysis.omnibus, ...(analysis.block_rank?.omnibus ?? [])].filter(
    (o) => o.chi2 !== null,
  );
  if (rows.length === 0) return null;
  return (
    <section className="card" aria-labelledby="analysis-friedman-title">
      <h2 id="analysis-friedman-title">Across all algorithms (Friedman)</h2>
      <div className="table-scroll">
        <table className="data-table" data-testid="omnibus-table">
          <thead>
            <tr>
              <th scope="col">measure</th>
              <th scope="col">block</th>
              <th scope="col">n</th>
              <th scope="col">χ²</th>
              <th scope="col">df</th>
              <th scope="col">p</th>
              <th scope="col">Kendall's W</th>
            </tr>
          </thead>
          <tbody>
            {rows.map((o) => (
              <tr key={`${o.measure}-${o.block}`}>
                <td>{measureName(o.measure)}</td>
                <td>{o.block}</td>
                <td>{o.n}</td>
                <td>{formatNumber(o.chi2)}</td>
                <td>{o.df}</td>
                <td>{formatP(o.p)}</td>
                <td>{formatNumber(o.kendall_w)}</td>
              </tr>
            ))}
          </tbody>
        </table>
      </div>
    </section>
  );
}
