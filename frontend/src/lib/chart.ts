/** Axis arithmetic for the dashboard's small SVG charts. */

export interface Extent {
  min: number;
  max: number;
}

/** The extent of values and their error bars (mean +- se); [0, 1] when there is nothing. */
export function extentWithErrors(
  points: ReadonlyArray<{ mean: number; se: number | null }>,
): Extent {
  let min = Infinity;
  let max = -Infinity;
  for (const p of points) {
    if (!Number.isFinite(p.mean)) continue;
    const se = p.se !== null && Number.isFinite(p.se) ? p.se : 0;
    min = Math.min(min, p.mean - se);
    max = Math.max(max, p.mean + se);
  }
  if (!Number.isFinite(min)) return { min: 0, max: 1 };
  if (min === max) return { min: min - 0.5, max: max + 0.5 };
  return { min, max };
}

/** "Nice" tick values (1, 2, 5 x 10^n steps) covering the extent, about `count` of them. */
export function niceTicks(extent: Extent, count = 5): number[] {
  const span = extent.max - extent.min;
  if (!(span > 0) || !Number.isFinite(span)) return [extent.min];
  const raw = span / Math.max(1, count);
  const magnitude = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * magnitude).find((s) => s >= raw) ?? 10 * magnitude;
  const start = Math.floor(extent.min / step) * step;
  const ticks: number[] = [];
  for (let v = start; v <= extent.max + step * 1e-9; v += step) {
    ticks.push(Number(v.toFixed(10)));
  }
  if ((ticks[ticks.length - 1] as number) < extent.max)
    ticks.push(Number((start + ticks.length * step).toFixed(10)));
  return ticks;
}

/**
 * Ticks of a fixed axis such as a Likert scale: every point when there are at most 11 of
 * them (1, 2, ... 7), else nice ticks inside it with both ends added, so the axis is always
 * labelled at the scale's minimum, where its bars start.
 */
export function rangeTicks(range: Extent): number[] {
  const { min, max } = range;
  if (Number.isInteger(min) && Number.isInteger(max) && max > min && max - min <= 10) {
    return Array.from({ length: max - min + 1 }, (_, i) => min + i);
  }
  const inside = niceTicks(range, 5).filter((t) => t > min && t < max);
  return [min, ...inside, max];
}

/** A linear map from the domain extent to pixel range [a, b]. */
export function linear(domain: Extent, a: number, b: number): (v: number) => number {
  const span = domain.max - domain.min || 1;
  return (v) => a + ((v - domain.min) / span) * (b - a);
}

export function formatNumber(v: number): string {
  if (!Number.isFinite(v)) return "–";
  const abs = Math.abs(v);
  if (abs !== 0 && (abs < 0.01 || abs >= 10_000)) return v.toExponential(1);
  return Number(v.toFixed(abs < 1 ? 2 : 1)).toString();
}
