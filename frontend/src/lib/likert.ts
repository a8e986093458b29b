/** Likert scales as the protocol gives them, and the questionnaire's completeness rules. */
import type { Scale, QuestionnaireOut } from "../api";

/** The scale's values from min to max (the order the radio inputs appear in). */
export function scaleValues(scale: Pick<Scale, "min" | "max">): number[] {
  const { min, max } = scale;
  if (!Number.isInteger(min) || !Number.isInteger(max) || max <= min) {
    throw new Error(`a Likert scale needs integer min < max, got ${min}..${max}`);
  }
  return Array.from({ length: max - min + 1 }, (_, i) => min + i);
}

/**
 * Anchor labels per value. The server sends `[{"value", "label"}]`; a map
 * from value to label, a list with one label per point, or a pair of labels
 * for the two ends are read too (protocol authors write all of these).
 */
export function anchorLabels(
  scale: Scale | { min: number; max: number; labels: unknown },
): Map<number, string> {
  const values = scaleValues(scale);
  const out = new Map<number, string>();
  const labels: unknown = scale.labels;
  const pairs =
    Array.isArray(labels) && labels.every((l) => l && typeof l === "object" && "value" in l);
  if (pairs) {
    for (const entry of labels as Array<{ value: unknown; label: unknown }>) {
      const v = Number(entry.value);
      if (Number.isInteger(v) && values.includes(v) && typeof entry.label === "string")
        out.set(v, entry.label);
    }
  } else if (Array.isArray(labels)) {
    const texts = labels.map(String);
    if (texts.length === values.length) {
      values.forEach((v, i) => out.set(v, texts[i] as string));
    } else if (texts.length === 2) {
      out.set(values[0] as number, texts[0] as string);
      out.set(values[values.length - 1] as number, texts[1] as string);
    }
  } else if (labels && typeof labels === "object") {
    for (const [key, text] of Object.entries(labels as Record<string, unknown>)) {
      const v = Number(key);
      if (Number.isInteger(v) && values.includes(v) && typeof text === "string") out.set(v, text);
    }
  }
  return out;
}

/** Item ids still without an answer, in the questionnaire's order. */
export function unanswered(
  q: Pick<QuestionnaireOut, "items" | "scale">,
  answers: Record<string, number>,
): string[] {
  const values = new Set(scaleValues(q.scale));
  return q.items.filter((item) => !values.has(answers[item.id] as number)).map((item) => item.id);
}

/** Keep only answers that fit this questionnaire (a stale draft may hold others). */
export function cleanAnswers(
  q: Pick<QuestionnaireOut, "items" | "scale">,
  answers: unknown,
): Record<string, number> {
  if (!answers || typeof answers !== "object") return {};
  const values = new Set(scaleValues(q.scale));
  const out: Record<string, number> = {};
  for (const item of q.items) {
    const v = (answers as Record<string, unknown>)[item.id];
    if (typeof v === "number" && values.has(v)) out[item.id] = v;
  }
  return out;
}
