/**
 * Small SVG charts for the dashboard: lines with standard-error bars (reward
 * by iteration) and grouped bars with error bars (questionnaire constructs,
 * block ranks). Every chart also renders its numbers as a table, which is
 * what screen readers get.
 */
import type { MeanSE } from "../api";
import { extentWithErrors, formatNumber, linear, niceTicks, rangeTicks } from "../lib/chart";

/** A summary statistic that has a value (charts skip the ones without participants yet). */
export interface Stat {
  mean: number;
  se: number | null;
  n: number;
}

export function hasMean<T extends MeanSE>(m: T | null | undefined): m is T & Stat {
  return !!m && typeof m.mean === "number" && Number.isFinite(m.mean);
}

// Colour-blind-safe categorical palette (Okabe-Ito).
export const SERIES_COLORS = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9"];

const W = 520;
const H = 260;
const M = { top: 16, right: 16, bottom: 40, left: 56 };

export interface LineSeries {
  name: string;
  points: Array<{ x: number } & Stat>;
}

export function LineChart({
  title,
  series,
  xLabel,
  yLabel,
  testId,
}: {
  title: string;
  series: LineSeries[];
  xLabel: string;
  yLabel: string;
  testId?: string;
}) {
  const all = series.flatMap((s) => s.points);
  const xs = all.map((p) => p.x);
  const xExtent = xs.length
    ? { min: Math.min(...xs), max: Math.max(...xs, Math.min(...xs) + 1) }
    : { min: 0, max: 1 };
  const yExtent = extentWithErrors(all);
  const yTicks = niceTicks(yExtent, 5);
  const yDomain = {
    min: Math.min(yExtent.min, yTicks[0] as number),
    max: Math.max(yExtent.max, yTicks[yTicks.length - 1] as number),
  };
  const x = linear(xExtent, M.left, W - M.right);
  const y = linear(yDomain, H - M.bottom, M.top);
  const xTicks = niceTicks(xExtent, Math.min(10, xExtent.max - xExtent.min)).filter((t) =>
    Number.isInteger(t),
  );

  return (
    <figure className="chart" data-testid={testId}>
      <figcaption>{title}</figcaption>
      {all.length === 0 ? (
        <p className="chart-empty">No data yet.</p>
      ) : (
        <svg
          viewBox={`0 0 ${W} ${H}`}
          role="img"
          aria-label={`${title} (the table below has the numbers)`}
        >
          {yTicks.map((t) => (
            <g key={`y${t}`}>
              <line x1={M.left} x2={W - M.right} y1={y(t)} y2={y(t)} className="grid" />
              <text x={M.left - 6} y={y(t) + 4} textAnchor="end" className="tick">
                {formatNumber(t)}
              </text>
            </g>
          ))}
          {xTicks.map((t) => (
            <text key={`x${t}`} x={x(t)} y={H - M.bottom + 16} textAnchor="middle" className="tick">
              {t}
            </text>
          ))}
          <text x={(M.left + W - M.right) / 2} y={H - 6} textAnchor="middle" className="axis-label">
            {xLabel}
          </text>
          <text
            x={14}
            y={(M.top + H - M.bottom) / 2}
            textAnchor="middle"
            className="axis-label"
            transform={`rotate(-90 14 ${(M.top + H - M.bottom) / 2})`}
          >
            {yLabel}
          </text>
          {series.map((s, i) => {
            const color = SERIES_COLORS[i % SERIES_COLORS.length];
            const pts = [...s.points].sort((a, b) => a.x - b.x);
            const dodge = (i - (series.length - 1) / 2) * 4;
            return (
              <g key={s.name} data-series={s.name}>
                <polyline
                  fill="none"
                  stroke={color}
                  strokeWidth={2}
                  points={pts.map((p) => `${x(p.x) + dodge},${y(p.mean)}`).join(" ")}
                />
                {pts.map((p) => (
                  <g key={p.x}>
                    {p.se !== null && (
                      <line
                        x1={x(p.x) + dodge}
                        x2={x(p.x) + dodge}
                        y1={y(p.mean - p.se)}
                        y2={y(p.mean + p.se)}
                        stroke={color}
                        strokeWidth={1.5}
                      />
                    )}
                    <circle cx={x(p.x) + dodge} cy={y(p.mean)} r={3.5} fill={color} />
                  </g>
                ))}
              </g>
            );
          })}
        </svg>
      )}
      <Legend names={series.map((s) => s.name)} />
      <table className="chart-table sr-only-table">
        <caption className="sr-only">{title}</caption>
        <thead>
          <tr>
            <th scope="col">Series</th>
            <th scope="col">{xLabel}</th>
            <th scope="col">Mean</th>
            <th scope="col">SE</th>
            <th scope="col">n</th>
          </tr>
        </thead>
        <tbody>
          {series.flatMap((s) =>
            s.points.map((p) => (
              <tr key={`${s.name}-${p.x}`}>
                <td>{s.name}</td>
                <td>{p.x}</td>
                <td>{formatNumber(p.mean)}</td>
                <td>{p.se === null ? "–" : formatNumber(p.se)}</td>
                <td>{p.n}</td>
              </tr>
            )),
          )}
        </tbody>
      </table>
    </figure>
  );
}

export interface BarGroup {
  name: string;
  /** series name -> value */
  values: Record<string, Stat | undefined>;
}

export function BarChart({
  title,
  groups,
  seriesNames,
  yLabel,
  yRange,
  testId,
}: {
  title: string;
  groups: BarGroup[];
  seriesNames: string[];
  yLabel: string;
  /** A fixed axis (e.g. the questionnaire scale); else from the data. */
  yRange?: { min: number; max: number };
  testId?: string;
}) {
  const values = groups.flatMap((g) =>
    seriesNames.map((s) => g.values[s]).filter((v): v is Stat => !!v),
  );
  const extent = yRange ?? extentWithErrors([...values, { mean: 0, se: 0 }]);
  const ticks = yRange ? rangeTicks(yRange) : niceTicks(extent, 5);
  const domain = yRange ?? {
    min: Math.min(extent.min, ticks[0] as number),
    max: Math.max(extent.max, ticks[ticks.length - 1] as number),
  };
  const y = linear(domain, H - M.bottom, M.top);
  const groupWidth = (W - M.left - M.right) / Math.max(1, groups.length);
  const barWidth = Math.min(36, (groupWidth * 0.8) / Math.max(1, seriesNames.length));

  return (
    <figure className="chart" data-testid={testId}>
      <figcaption>{title}</figcaption>
      {values.length === 0 ? (
        <p className="chart-empty">No data yet.</p>
      ) : (
        <svg
          viewBox={`0 0 ${W} ${H}`}
          role="img"
          aria-label={`${title} (the table below has the numbers)`}
        >
          {ticks
            .filter((t) => t >= domain.min && t <= domain.max)
            .map((t) => (
              <g key={t}>
                <line x1={M.left} x2={W - M.right} y1={y(t)} y2={y(t)} className="grid" />
                <text x={M.left - 6} y={y(t) + 4} textAnchor="end" className="tick">
                  {formatNumber(t)}
                </text>
              </g>
            ))}
          <text
            x={14}
            y={(M.top + H - M.bottom) / 2}
            textAnchor="middle"
            className="axis-label"
            transform={`rotate(-90 14 ${(M.top + H - M.bottom) / 2})`}
          >
            {yLabel}
          </text>
          {groups.map((g, gi) => {
            const gx = M.left + gi * groupWidth + groupWidth / 2;
            const x0 = gx - (barWidth * seriesNames.length) / 2;
            return (
              <g key={g.name}>
                <text x={gx} y={H - M.bottom + 16} textAnchor="middle" className="tick">
                  {g.name}
                </text>
                {seriesNames.map((s, si) => {
                  const v = g.values[s];
                  if (!v) return null;
                  const color = SERIES_COLORS[si % SERIES_COLORS.length];
                  const bx = x0 + si * barWidth;
                  const base = y(Math.max(domain.min, Math.min(domain.max, 0)));
                  const top = y(v.mean);
                  return (
                    <g key={s}>
                      {/* At least 2 px tall, so a value of exactly zero still shows as a bar. */}
                      <rect
                        x={bx + 2}
                        width={barWidth - 4}
                        y={Math.min(base, top) - (Math.abs(base - top) < 2 ? 1 : 0)}
                        height={Math.max(2, Math.abs(base - top))}
                        fill={color}
                      />
                      <text
                        x={bx + barWidth / 2}
                        y={Math.min(base, top, v.se !== null ? y(v.mean + v.se) : top) - 4}
                        textAnchor="middle"
                        className="tick value"
                      >
                        {formatNumber(v.mean)}
                      </text>
                      {v.se !== null && (
                        <line
                          x1={bx + barWidth / 2}
                          x2={bx + barWidth / 2}
                          y1={y(v.mean - v.se)}
                          y2={y(v.mean + v.se)}
                          stroke="#222"
                          strokeWidth={1.5}
                        />
                      )}
                    </g>
                  );
                })}
              </g>
            );
          })}
        </svg>
      )}
      <Legend names={seriesNames} />
      <table className="chart-table sr-only-table">
        <caption className="sr-only">{title}</caption>
        <thead>
          <tr>
            <th scope="col">Group</th>
            <th scope="col">Series</th>
            <th scope="col">Mean</th>
            <th scope="col">SE</th>
            <th scope="col">n</th>
          </tr>
        </thead>
        <tbody>
          {groups.flatMap((g) =>
            seriesNames.map((s) => {
              const v = g.values[s];
              return v ? (
                <tr key={`${g.name}-${s}`}>
                  <td>{g.name}</td>
                  <td>{s}</td>
                  <td>{formatNumber(v.mean)}</td>
                  <td>{v.se === null ? "–" : formatNumber(v.se)}</td>
                  <td>{v.n}</td>
                </tr>
              ) : null;
            }),
          )}
        </tbody>
      </table>
    </figure>
  );
}

function Legend({ names }: { names: string[] }) {
  return (
    <ul className="legend" aria-hidden="true">
      {names.map((n, i) => (
        <li key={n}>
          <span
            className="swatch"
            style={{ background: SERIES_COLORS[i % SERIES_COLORS.length] }}
          />
          {n}
        </li>
      ))}
    </ul>
  );
}
