/** Text for the analysis tab: numbers, p-values and names as the report writes them. */
import type { Comparison, StudyAnalysis } from "../api";

/** A number with `digits` decimals, or a dash when there is none. */
export function formatNumber(value: number | null | undefined, digits = 2): string {
  return value === null || value === undefined ? "–" : value.toFixed(digits);
}

/** p as the paper prints it: ".032", "< .001", or a dash. */
export function formatP(p: number | null | undefined): string {
  if (p === null || p === undefined) return "–";
  if (p < 0.001) return "< .001";
  return p.toFixed(3).replace(/^0\./, ".");
}

/** The measure's name in tables: a scale as named in the protocol, the block rank spelled out. */
export function measureName(measure: string): string {
  return measure === "block_rank" ? "block rank" : measure;
}

/** A confidence interval "[lo, hi]", or a dash. */
export function formatInterval(ci: number[] | null | undefined): string {
  if (!ci || ci.length !== 2) return "–";
  return `[${formatNumber(ci[0])}, ${formatNumber(ci[1])}]`;
}

/** Every pairwise test of the analysis (scales, then the block rank) in the report's order. */
export function allComparisons(analysis: StudyAnalysis): Comparison[] {
  return [...analysis.comparisons, ...(analysis.block_rank?.comparisons ?? [])];
}

/** Why participants were left out, counted by reason, most frequent first. */
export function exclusionCounts(analysis: StudyAnalysis): Array<[string, number]> {
  const counts = new Map<string, number>();
  for (const e of analysis.n.excluded) {
    for (const reason of e.reasons) {
      // "incomplete (at step ranking)" and "... (at step consent)" count as one reason.
      const key = reason.replace(/ \(.*\)$/, "").replace(/: .*$/, "");
      counts.set(key, (counts.get(key) ?? 0) + 1);
    }
  }
  return [...counts.entries()].sort((a, b) => b[1] - a[1] || a[0].localeCompare(b[0]));
}
