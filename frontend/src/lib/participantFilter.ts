/**
 * Which participants the dashboard lists: real people, simulated ones (pilots,
 * load tests), the researcher's previews, and those excluded from analysis.
 * Excluded is a state on top of a kind (an excluded participant is also real or
 * simulated); every other kind is exactly one of real, simulated or preview.
 */

export type ParticipantKind = "real" | "simulated" | "preview";
export type ParticipantFilter = "all" | ParticipantKind | "excluded";

/** The fields of a participant that decide its kind. */
export interface Classified {
  simulated: boolean;
  preview: boolean;
  excluded_at: string | null;
}

export function kindOf(p: Classified): ParticipantKind {
  if (p.preview) return "preview";
  return p.simulated ? "simulated" : "real";
}

export function matches(p: Classified, filter: ParticipantFilter): boolean {
  if (filter === "all") return true;
  if (filter === "excluded") return p.excluded_at !== null;
  return kindOf(p) === filter;
}

export function filterParticipants<T extends Classified>(
  list: readonly T[],
  filter: ParticipantFilter,
): T[] {
  return list.filter((p) => matches(p, filter));
}

/** How many participants each filter would list, for the filter's own labels. */
export function countByFilter(list: readonly Classified[]): Record<ParticipantFilter, number> {
  const counts: Record<ParticipantFilter, number> = {
    all: list.length,
    real: 0,
    simulated: 0,
    preview: 0,
    excluded: 0,
  };
  for (const p of list) {
    counts[kindOf(p)] += 1;
    if (p.excluded_at !== null) counts.excluded += 1;
  }
  return counts;
}

export const FILTER_LABELS: Record<ParticipantFilter, string> = {
  all: "All",
  real: "Real",
  simulated: "Simulated",
  preview: "Previews",
  excluded: "Excluded",
};
