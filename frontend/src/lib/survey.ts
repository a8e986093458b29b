/**
 * The survey's answers as the screen holds them, their checks, and the body
 * the server takes (`POST /api/v1/session/survey`).
 *
 * The checks are the server's own (services/session/checks.py), run here
 * first so the participant sees every problem beside its question; the
 * server checks again and its refusal is shown as it says it.
 */
import type { SurveyIn, SurveyItemOut } from "../api";

/** What the screen holds: per item the option(s) chosen or the text typed. */
export interface SurveyDraft {
  /** single: an option ("" for none); multiple: options; number and text: what was typed. */
  values: Record<string, string | string[]>;
  /** Items answered "Prefer not to say". */
  declined: string[];
}

export function emptySurvey(): SurveyDraft {
  return { values: {}, declined: [] };
}

/** Characters as the server counts them (code points, so an emoji is one). */
export function characterCount(text: string): number {
  return [...text].length;
}

// Control characters other than tab and newline (the server refuses them).
// eslint-disable-next-line no-control-regex
const CONTROL = /[\u0000-\u0008\u000b-\u001f\u007f-\u009f]/;

/** A typed number as a number (a decimal comma is read as a point), or null. */
export function parseNumber(text: string): number | null {
  const t = text.trim().replace(",", ".");
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(t)) return null;
  const n = Number(t);
  return Number.isFinite(n) ? n : null;
}

function fmt(n: number): string {
  return String(n);
}

/** The accepted range of a number item, as a phrase ("a whole number from 18 to 99"). */
export function numberRule(item: Pick<SurveyItemOut, "min" | "max" | "integer">): string {
  const what = item.integer ? "a whole number" : "a number";
  if (item.min !== null && item.max !== null)
    return `${what} from ${fmt(item.min)} to ${fmt(item.max)}`;
  if (item.min !== null) return `${what} of at least ${fmt(item.min)}`;
  if (item.max !== null) return `${what} of at most ${fmt(item.max)}`;
  return what;
}

function isEmpty(value: string | string[] | undefined): boolean {
  if (value === undefined) return true;
  if (Array.isArray(value)) return value.length === 0;
  return value.trim() === "";
}

/** Why an item's answer cannot be sent, or null when it can. */
export function itemProblem(item: SurveyItemOut, draft: SurveyDraft): string | null {
  if (draft.declined.includes(item.id)) return null;
  const value = draft.values[item.id];
  if (isEmpty(value)) {
    if (!item.required) return null;
    return item.kind === "multiple"
      ? "Please choose at least one option."
      : item.kind === "single"
        ? "Please choose an option."
        : "Please answer this question.";
  }
  switch (item.kind) {
    case "single":
      return typeof value === "string" && item.options.includes(value)
        ? null
        : "Please choose one of the options.";
    case "multiple":
      return Array.isArray(value) && value.every((v) => item.options.includes(v))
        ? null
        : "Please choose among the options.";
    case "number": {
      const n = typeof value === "string" ? parseNumber(value) : null;
      const rule = numberRule(item);
      if (n === null) return `Please enter ${rule}.`;
      if (item.integer && !Number.isInteger(n)) return `Please enter ${rule}.`;
      if ((item.min !== null && n < item.min) || (item.max !== null && n > item.max)) {
        return `Please enter ${rule}.`;
      }
      return null;
    }
    case "text": {
      const text = typeof value === "string" ? value : "";
      const n = characterCount(text);
      if (n > item.max_length) {
        return `This answer has ${n} characters; please shorten it to ${item.max_length} at most.`;
      }
      if (CONTROL.test(text)) return "This answer contains characters that cannot be stored.";
      return null;
    }
  }
}

/** Item id -> problem, for every item that has one, in the survey's order. */
export function surveyProblems(
  items: readonly SurveyItemOut[],
  draft: SurveyDraft,
): Map<string, string> {
  const out = new Map<string, string>();
  for (const item of items) {
    const problem = itemProblem(item, draft);
    if (problem) out.set(item.id, problem);
  }
  return out;
}

/** The request body: every answered item, and the items declined. Check `surveyProblems` first. */
export function surveyBody(items: readonly SurveyItemOut[], draft: SurveyDraft): SurveyIn {
  const answers: SurveyIn["answers"] = {};
  const declined: string[] = [];
  for (const item of items) {
    if (draft.declined.includes(item.id) && item.prefer_not_to_say) {
      declined.push(item.id);
      continue;
    }
    const value = draft.values[item.id];
    if (isEmpty(value)) continue;
    if (item.kind === "multiple" && Array.isArray(value)) {
      // In the order the options are listed, whatever order they were ticked in.
      answers[item.id] = item.options.filter((o) => value.includes(o));
    } else if (item.kind === "number" && typeof value === "string") {
      const n = parseNumber(value);
      if (n !== null) answers[item.id] = n;
    } else if (typeof value === "string") {
      answers[item.id] = value;
    }
  }
  return { answers, prefer_not_to_say: declined };
}

/** A saved draft, keeping only what still fits the survey (a stale one may hold other items). */
export function cleanSurvey(items: readonly SurveyItemOut[], raw: unknown): SurveyDraft {
  if (typeof raw !== "object" || raw === null) return emptySurvey();
  const r = raw as { values?: unknown; declined?: unknown };
  const values: Record<string, string | string[]> = {};
  const stored =
    typeof r.values === "object" && r.values !== null ? (r.values as Record<string, unknown>) : {};
  for (const item of items) {
    const v = stored[item.id];
    if (item.kind === "multiple") {
      if (Array.isArray(v)) {
        const chosen = v.filter(
          (o): o is string => typeof o === "string" && item.options.includes(o),
        );
        if (chosen.length > 0) values[item.id] = [...new Set(chosen)];
      }
    } else if (typeof v === "string") {
      if (item.kind !== "single" || item.options.includes(v)) values[item.id] = v;
    }
  }
  const offered = new Set(items.filter((i) => i.prefer_not_to_say).map((i) => i.id));
  const declined = Array.isArray(r.declined)
    ? r.declined.filter((id): id is string => typeof id === "string" && offered.has(id))
    : [];
  return { values, declined: [...new Set(declined)] };
}
