/**
 * The participant's unsent work on the current screen, kept in
 * localStorage so that a reload or a reopened tab shows exactly what was
 * there: the arrangement of the boxes, the play counts, the time spent,
 * and a submit that was pressed but not yet acknowledged (resent with the
 * same `client_event_id`, so the server applies it at most once).
 *
 * Drafts are keyed by participant token and query (or screen) id; a draft
 * for a query the server no longer shows is simply never read again, and
 * `prune` removes it.
 */
import type { RankingTiming } from "../api";
import { type ViewingState, parseViewing } from "./viewing";

export interface PendingSubmit {
  client_event_id: string;
  ranking: string[];
  plays: Record<string, number>;
  elapsed_ms: number;
  /** The query's moments on the clock of the page that pressed Submit (RankingTiming). */
  timing?: RankingTiming;
}

export interface Draft {
  slots: (string | null)[];
  plays: Record<string, number>;
  /** Time on this screen before the current page load, in ms. */
  elapsed_ms: number;
  pending_submit: PendingSubmit | null;
  /** What has been watched of the query's clips (drafts from before it have none). */
  viewing?: ViewingState;
}

export interface KeyValueStore {
  getItem(key: string): string | null;
  setItem(key: string, value: string): void;
  removeItem(key: string): void;
  readonly length: number;
  key(index: number): string | null;
}

const PREFIX = "preflab.draft.v1";

export function draftKey(token: string, screenId: string): string {
  return `${PREFIX}:${token}:${screenId}`;
}

function isStringOrNullArray(value: unknown): value is (string | null)[] {
  return Array.isArray(value) && value.every((v) => v === null || typeof v === "string");
}

function isCountMap(value: unknown): value is Record<string, number> {
  return (
    typeof value === "object" &&
    value !== null &&
    !Array.isArray(value) &&
    Object.values(value).every((v) => Number.isInteger(v) && (v as number) >= 0)
  );
}

function parsePending(value: unknown): PendingSubmit | null {
  if (typeof value !== "object" || value === null) return null;
  const p = value as Record<string, unknown>;
  if (
    typeof p.client_event_id !== "string" ||
    !Array.isArray(p.ranking) ||
    !p.ranking.every((r) => typeof r === "string") ||
    !isCountMap(p.plays) ||
    typeof p.elapsed_ms !== "number"
  ) {
    return null;
  }
  const pending: PendingSubmit = {
    client_event_id: p.client_event_id,
    ranking: p.ranking as string[],
    plays: p.plays,
    elapsed_ms: p.elapsed_ms,
  };
  const timing = parseTiming(p.timing);
  if (timing) pending.timing = timing;
  return pending;
}

/** A saved RankingTiming, or null when absent or malformed (the ranking is sent without it). */
function parseTiming(value: unknown): RankingTiming | null {
  if (typeof value !== "object" || value === null) return null;
  const t = value as Record<string, unknown>;
  const ms = (x: unknown): x is number => typeof x === "number" && Number.isFinite(x) && x >= 0;
  const optional = (x: unknown): x is number | null | undefined =>
    x === null || x === undefined || ms(x);
  if (!ms(t.query_shown_ms) || !ms(t.submitted_ms)) return null;
  if (!optional(t.clips_ready_ms) || !optional(t.first_play_ms)) return null;
  return {
    query_shown_ms: t.query_shown_ms,
    clips_ready_ms: t.clips_ready_ms ?? null,
    first_play_ms: t.first_play_ms ?? null,
    submitted_ms: t.submitted_ms,
  };
}

/** Read a draft; anything malformed (an old format, a hand edit) reads as no draft. */
export function loadDraft(store: KeyValueStore, token: string, screenId: string): Draft | null {
  let raw: string | null;
  try {
    raw = store.getItem(draftKey(token, screenId));
  } catch {
    return null; // storage disabled (private mode): the app works without drafts
  }
  if (!raw) return null;
  let value: unknown;
  try {
    value = JSON.parse(raw);
  } catch {
    return null;
  }
  if (typeof value !== "object" || value === null) return null;
  const d = value as Record<string, unknown>;
  if (!isStringOrNullArray(d.slots) || !isCountMap(d.plays) || typeof d.elapsed_ms !== "number") {
    return null;
  }
  return {
    slots: d.slots,
    plays: d.plays,
    elapsed_ms: Math.max(0, d.elapsed_ms),
    pending_submit: parsePending(d.pending_submit),
    ...(d.viewing !== undefined ? { viewing: parseViewing(d.viewing) } : {}),
  };
}

export function saveDraft(
  store: KeyValueStore,
  token: string,
  screenId: string,
  draft: Draft,
): void {
  try {
    store.setItem(draftKey(token, screenId), JSON.stringify(draft));
  } catch {
    // Quota or disabled storage: losing the draft only costs the arrangement.
  }
}

/** Remove this participant's drafts except the one for `keepScreenId`. */
export function prune(store: KeyValueStore, token: string, keepScreenId: string | null): void {
  const prefix = `${PREFIX}:${token}:`;
  const keep = keepScreenId === null ? null : draftKey(token, keepScreenId);
  try {
    const doomed: string[] = [];
    for (let i = 0; i < store.length; i += 1) {
      const key = store.key(i);
      if (key?.startsWith(prefix) && key !== keep) doomed.push(key);
    }
    doomed.forEach((key) => store.removeItem(key));
  } catch {
    // Storage unavailable: nothing to prune.
  }
}

/**
 * An RFC 4122 version-4 id from `crypto.getRandomValues`, which (unlike
 * `crypto.randomUUID`) also exists on plain-http lab machines, where the
 * page is not a secure context.
 */
export function uuid4(
  random: (bytes: Uint8Array) => Uint8Array = (b) => crypto.getRandomValues(b),
): string {
  const bytes = random(new Uint8Array(16));
  bytes[6] = ((bytes[6] as number) & 0x0f) | 0x40;
  bytes[8] = ((bytes[8] as number) & 0x3f) | 0x80;
  const hex = Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  return `${hex.slice(0, 8)}-${hex.slice(8, 12)}-${hex.slice(12, 16)}-${hex.slice(16, 20)}-${hex.slice(20)}`;
}

/** Answers of a form screen (questionnaire, survey, comprehension), kept like the ranking draft;
 * the screen checks what it reads back against what it shows. */
export function loadAnswers(store: KeyValueStore, token: string, screenId: string): unknown {
  try {
    const raw = store.getItem(draftKey(token, screenId));
    return raw ? (JSON.parse(raw) as unknown) : null;
  } catch {
    return null;
  }
}

export function saveAnswers(
  store: KeyValueStore,
  token: string,
  screenId: string,
  answers: unknown,
): void {
  try {
    store.setItem(draftKey(token, screenId), JSON.stringify(answers));
  } catch {
    // Storage unavailable: the answers stay on screen, only a reload would lose them.
  }
}
