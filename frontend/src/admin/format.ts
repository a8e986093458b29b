/** Text for the dashboard's tables. */
import type { ParticipantProgress, Step } from "../api";

/** Where a participant is in the study. */
export type ParticipantPosition = Pick<
  ParticipantProgress,
  "step" | "block_index" | "trial_index" | "iteration"
>;

export function formatTime(iso: string | null | undefined): string {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

/** "just now", "4 min ago", "3 h ago", else the date. */
export function formatAgo(iso: string | null | undefined, now: Date = new Date()): string {
  if (!iso) return "never";
  const d = new Date(iso);
  const seconds = Math.round((now.getTime() - d.getTime()) / 1000);
  if (Number.isNaN(seconds)) return iso;
  if (seconds < 45) return "just now";
  if (seconds < 3600) return `${Math.round(seconds / 60)} min ago`;
  if (seconds < 86_400) return `${Math.round(seconds / 3600)} h ago`;
  return formatTime(iso);
}

const STEP_NAMES: Record<Step, string> = {
  device_check: "device check",
  consent: "consent",
  instructions: "instructions",
  comprehension: "comprehension check",
  ranking: "ranking",
  questionnaire: "questionnaire",
  block_ranking: "block ranking",
  survey: "survey",
  done: "done",
};

export function formatProgress(p: ParticipantPosition | null | undefined): string {
  if (!p || !p.step) return "–";
  const step = (STEP_NAMES as Record<string, string | undefined>)[p.step] ?? p.step;
  if (p.block_index === null || p.block_index === undefined) return step;
  const parts: string[] = [];
  if (p.block_index !== null && p.block_index !== undefined)
    parts.push(`block ${p.block_index + 1}`);
  if (p.trial_index !== null && p.trial_index !== undefined)
    parts.push(`trial ${p.trial_index + 1}`);
  if (p.step === "ranking" && p.iteration !== null && p.iteration !== undefined) {
    parts.push(`query ${p.iteration + 1}`);
  }
  return `${parts.join(" · ")}${parts.length ? " — " : ""}${step}`;
}

/**
 * The condition order as one line per block: "physical: cmaes-ig × cup, ...".
 * Accepts the server's `{blocks: [{block, trials: [{algorithm, variant}]}]}`;
 * any other shape is shown as compact JSON rather than hidden.
 */
export function formatConditionOrder(value: unknown): string[] {
  const blocks =
    value && typeof value === "object" && Array.isArray((value as { blocks?: unknown }).blocks)
      ? ((value as { blocks: unknown[] }).blocks as unknown[])
      : Array.isArray(value)
        ? value
        : null;
  if (!blocks) return value === null || value === undefined ? [] : [JSON.stringify(value)];
  return blocks.map((b) => {
    if (!b || typeof b !== "object") return JSON.stringify(b);
    const block = b as { block?: unknown; name?: unknown; trials?: unknown };
    const name = String(block.block ?? block.name ?? "?");
    const trials = Array.isArray(block.trials)
      ? block.trials.map((t) => {
          if (!t || typeof t !== "object") return String(t);
          const trial = t as { algorithm?: unknown; variant?: unknown };
          return `${String(trial.algorithm ?? "?")} × ${String(trial.variant ?? "?")}`;
        })
      : [];
    return `${name}: ${trials.join(", ")}`;
  });
}

/** Absolute participant link: the server may give a path, which is relative to this page's origin. */
export function absoluteUrl(url: string, origin: string): string {
  try {
    return new URL(url, origin).toString();
  } catch {
    return url;
  }
}

/**
 * A condition key (`physical[cmaes-ig:marker,cmaes:cup]|social[...]`) as one line per block,
 * like `formatConditionOrder`; a key of another shape is shown as it is.
 */
export function formatConditionKey(key: string): string[] {
  const blocks = key.split("|");
  const lines = blocks.map((b) => {
    const m = /^([^[\]]+)\[([^[\]]*)\]$/.exec(b);
    if (!m) return null;
    const trials = (m[2] as string)
      .split(",")
      .filter(Boolean)
      .map((t) => t.replace(":", " × "));
    return `${m[1]}: ${trials.join(", ")}`;
  });
  return lines.every((l): l is string => l !== null) ? lines : [key];
}

const SOURCE_NAMES: Record<ParticipantProgress["source"], string> = {
  researcher: "researcher's link",
  join: "public link",
  enrol: "enrol API",
};

/** How the participant arrived. */
export function formatSource(source: ParticipantProgress["source"]): string {
  return SOURCE_NAMES[source] ?? source;
}

const OUTCOME_NAMES: Record<NonNullable<ParticipantProgress["outcome"]>, string> = {
  completed: "completed",
  declined: "declined consent",
  screened_out: "screened out",
  timed_out: "timed out",
};

/** How the session ended, or that it goes on. */
export function formatOutcome(outcome: ParticipantProgress["outcome"]): string {
  return outcome === null ? "under way" : (OUTCOME_NAMES[outcome] ?? outcome);
}
