/**
 * Viewing records: how much of each clip was watched, and whether every
 * candidate of a query has been watched to the end (the protocol's
 * `require_full_view`). Audio is listened to the same way (an `<audio>`
 * element's `played`); an image or a live drawing is viewed in full once
 * shown (the viewer reports it as played and ended at once).
 *
 * A `<video>` element's `played` TimeRanges say which parts of the clip it
 * has played. The watched fraction of an item is the union of everything
 * played of it during the query (over every viewing, in every `<video>`
 * element that showed it) divided by its duration: replaying the first
 * second ten times still counts one second.
 */

/** A played stretch of a clip, in seconds from its start. */
export type Interval = [start: number, end: number];

/** What `HTMLMediaElement.played` is (a structural type, so tests need no DOM). */
export interface TimeRangesLike {
  readonly length: number;
  start(index: number): number;
  end(index: number): number;
}

export function intervalsOf(ranges: TimeRangesLike): Interval[] {
  const out: Interval[] = [];
  for (let i = 0; i < ranges.length; i += 1) out.push([ranges.start(i), ranges.end(i)]);
  return out;
}

function isInterval(value: unknown): value is Interval {
  return (
    Array.isArray(value) &&
    value.length === 2 &&
    value.every((v) => typeof v === "number" && Number.isFinite(v)) &&
    (value[0] as number) <= (value[1] as number)
  );
}

/** The union of `intervals` as sorted, disjoint intervals (touching ones are joined). */
export function mergeIntervals(intervals: readonly Interval[]): Interval[] {
  const sorted = intervals
    .filter(isInterval)
    .map(([a, b]): Interval => [a, b])
    .sort((x, y) => x[0] - y[0]);
  const out: Interval[] = [];
  for (const [start, end] of sorted) {
    const last = out[out.length - 1];
    if (last && start <= last[1]) last[1] = Math.max(last[1], end);
    else out.push([start, end]);
  }
  return out;
}

/** The share of a clip of `durationS` seconds that `intervals` cover, 0..1 (0 while unknown). */
export function watchedFraction(intervals: readonly Interval[], durationS: number | null): number {
  if (durationS === null || !Number.isFinite(durationS) || durationS <= 0) return 0;
  let covered = 0;
  for (const [start, end] of mergeIntervals(intervals)) {
    covered += Math.max(0, Math.min(end, durationS) - Math.max(start, 0));
  }
  return Math.min(1, Math.max(0, covered / durationS));
}

import type { StimulusKind } from "../api";
import { type Shown, stimulusOf } from "./stimulus";

/** The key of an item's viewing record: what the clip was of, and which one. */
export function viewKey(
  clipKind: "candidate" | "favorite" | "predicted_best",
  id: string | number,
): string {
  return `${clipKind}:${id}`;
}

/** What a query's viewing records hold; kept in the screen's draft across reloads. */
export interface ViewingState {
  /** View key -> the union of what has been played of that item during the query. */
  watched: Record<string, Interval[]>;
  /** Candidate ids whose clip has played to its end at least once (an `ended` event). */
  ended: string[];
}

export function emptyViewing(): ViewingState {
  return { watched: {}, ended: [] };
}

/** A viewing state read from storage; anything malformed is dropped, not trusted. */
export function parseViewing(value: unknown): ViewingState {
  if (typeof value !== "object" || value === null) return emptyViewing();
  const v = value as Record<string, unknown>;
  const watched: Record<string, Interval[]> = {};
  if (typeof v.watched === "object" && v.watched !== null && !Array.isArray(v.watched)) {
    for (const [key, list] of Object.entries(v.watched as Record<string, unknown>)) {
      if (Array.isArray(list)) watched[key] = mergeIntervals(list.filter(isInterval));
    }
  }
  const ended = Array.isArray(v.ended)
    ? v.ended.filter((id): id is string => typeof id === "string")
    : [];
  return { watched, ended: [...new Set(ended)] };
}

/** Add what an element has played of the item `key`; gives the new state and the fraction. */
export function addPlayed(
  state: ViewingState,
  key: string,
  played: readonly Interval[],
  durationS: number | null,
): { state: ViewingState; fraction: number } {
  const merged = mergeIntervals([...(state.watched[key] ?? []), ...played]);
  return {
    state: { ...state, watched: { ...state.watched, [key]: merged } },
    fraction: watchedFraction(merged, durationS),
  };
}

export function markEnded(state: ViewingState, candidateId: string): ViewingState {
  if (state.ended.includes(candidateId)) return state;
  return { ...state, ended: [...state.ended, candidateId] };
}

/**
 * The candidates still to be watched to the end before the ranking can be
 * submitted, in the query's order. Only an `ended` of the candidate itself
 * counts (its copy in the Favorite box or the predicted best do not); items
 * without a stimulus have nothing to watch.
 */
export function unwatchedCandidates(
  candidates: readonly (Shown & { id: string })[],
  ended: readonly string[],
): string[] {
  const done = new Set(ended);
  return candidates.filter((c) => stimulusOf(c) !== null && !done.has(c.id)).map((c) => c.id);
}

/** What still needs doing to `n` items of a kind: "watch 2 more clips to the end". */
export function toWatch(n: number, kind: StimulusKind = "video"): string {
  switch (kind) {
    case "audio":
      return `listen to ${n === 1 ? "1 more recording" : `${n} more recordings`} to the end`;
    case "image":
      return `view ${n === 1 ? "1 more image" : `${n} more images`}`;
    case "live":
      return `view ${n === 1 ? "1 more candidate" : `${n} more candidates`}`;
    default:
      return `watch ${n === 1 ? "1 more clip" : `${n} more clips`} to the end`;
  }
}

/** "B", "B and C", "A, B and C" (or "A, B or C"). */
export function listLabels(labels: readonly string[], conjunction: "and" | "or" = "and"): string {
  if (labels.length <= 1) return labels[0] ?? "";
  return `${labels.slice(0, -1).join(", ")} ${conjunction} ${labels[labels.length - 1]}`;
}

/** What the ranking screen needs before Submit, as the hint beside the button says it. */
export function submitHint(state: {
  filled: number;
  slots: number;
  allReady: boolean;
  /** Labels of the candidates still to be watched to the end (empty when not required). */
  unwatched: readonly string[];
  sending: boolean;
  /** The query's stimulus kind (video when absent). */
  kind?: StimulusKind;
}): string {
  if (state.sending) return "Sending…";
  // Each need as [what to do, its detail].
  const needs: Array<[string, string]> = [];
  if (state.filled < state.slots) {
    needs.push(["fill every rank", `${state.filled} of ${state.slots} filled`]);
  }
  const n = state.unwatched.length;
  if (n > 0) {
    needs.push([toWatch(n, state.kind), listLabels(state.unwatched)]);
  }
  const [first, second] = needs;
  if (first && second) {
    return `To submit, ${first[0]} (${first[1]}) and ${second[0]} (${second[1]}).`;
  }
  if (first) return `${first[0][0]?.toUpperCase()}${first[0].slice(1)} to submit (${first[1]}).`;
  if (state.allReady) return "Ready to submit.";
  return state.kind === "audio"
    ? "Waiting for every recording to load."
    : state.kind === "image"
      ? "Waiting for every image to load."
      : "Waiting for every clip to load.";
}
