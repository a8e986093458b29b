/** The comprehension check's answers as the screen keeps them between attempts and reloads. */
import type { ComprehensionOut } from "../api";

/**
 * The answers of a saved draft `{attempt, answers}` that still fit: options of this check's
 * questions, without those found wrong since the draft was saved.
 */
export function restoreChoices(
  c: Pick<ComprehensionOut, "questions" | "attempt" | "wrong">,
  raw: unknown,
): Record<string, string> {
  const out: Record<string, string> = {};
  if (typeof raw !== "object" || raw === null) return out;
  const draft = raw as { attempt?: unknown; answers?: unknown };
  if (typeof draft.answers !== "object" || draft.answers === null) return out;
  const stale = typeof draft.attempt !== "number" || draft.attempt < c.attempt;
  for (const q of c.questions) {
    const v = (draft.answers as Record<string, unknown>)[q.id];
    if (stale && c.wrong.includes(q.id)) continue;
    if (typeof v === "string" && q.options.includes(v)) out[q.id] = v;
  }
  return out;
}

/** "question 2", "questions 1 and 3": the 1-based numbers of `ids` among the questions. */
export function questionNumbers(
  c: Pick<ComprehensionOut, "questions">,
  ids: readonly string[],
): string {
  const numbers = c.questions.flatMap((q, i) => (ids.includes(q.id) ? [String(i + 1)] : []));
  if (numbers.length <= 1) return `question ${numbers[0] ?? ""}`;
  return `questions ${numbers.slice(0, -1).join(", ")} and ${numbers[numbers.length - 1]}`;
}
