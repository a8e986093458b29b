/**
 * A protocol problem as the dashboard lists it, one per line: where it is in the
 * file (line and column, as the server found them) and in the protocol (the
 * field path), then the server's sentence.
 */

export interface ProtocolProblemLike {
  path?: string;
  field?: string;
  line?: number | null;
  column?: number | null;
  message: string;
}

/** "line 12, column 5" / "line 12" / "" (the file as a whole). */
export function problemPlace(p: ProtocolProblemLike): string {
  if (typeof p.line !== "number") return "";
  return typeof p.column === "number" ? `line ${p.line}, column ${p.column}` : `line ${p.line}`;
}

/** The field path, whichever name the answer used for it ('' = the whole file). */
export function problemField(p: ProtocolProblemLike): string {
  return p.field ?? p.path ?? "";
}

/** Problems in file order: by line, then column; those without a line come first. */
export function sortProblems<T extends ProtocolProblemLike>(problems: readonly T[]): T[] {
  const key = (p: T): [number, number] => [p.line ?? 0, p.column ?? 0];
  return [...problems].sort((a, b) => {
    const [la, ca] = key(a);
    const [lb, cb] = key(b);
    return la - lb || ca - cb;
  });
}
