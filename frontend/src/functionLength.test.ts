/**
 * No function of the front end is longer than 250 lines (a component counts with its whole
 * body): past that a screen holds several concerns at once, and reads as one. The generated
 * OpenAPI types are not code anyone writes.
 */
import { readFileSync, readdirSync } from "node:fs";
import { join, relative } from "node:path";
import { fileURLToPath } from "node:url";
import ts from "typescript";
import { describe, expect, it } from "vitest";

const MAX_LINES = 250;
const SRC = fileURLToPath(new URL(".", import.meta.url));

/** Every TypeScript source of src/, but the generated one. */
function sourceFiles(dir: string = SRC): string[] {
  return readdirSync(dir, { withFileTypes: true }).flatMap((entry) => {
    const path = join(dir, entry.name);
    if (entry.isDirectory()) return entry.name === "generated" ? [] : sourceFiles(path);
    return /\.tsx?$/.test(entry.name) ? [path] : [];
  });
}

function parse(path: string): ts.SourceFile {
  const kind = path.endsWith(".tsx") ? ts.ScriptKind.TSX : ts.ScriptKind.TS;
  return ts.createSourceFile(path, readFileSync(path, "utf8"), ts.ScriptTarget.Latest, true, kind);
}

/** The function's name as a reader finds it: its own, or that of what it is assigned to. */
function nameOf(node: ts.FunctionLikeDeclaration, file: ts.SourceFile): string {
  if (node.name) return node.name.getText(file);
  const parent = node.parent;
  if (ts.isVariableDeclaration(parent) || ts.isPropertyAssignment(parent)) {
    return parent.name.getText(file);
  }
  return "(anonymous)";
}

/** Each function of the file with a body: where it starts and how many lines it spans. */
function functionLengths(file: ts.SourceFile): { name: string; line: number; lines: number }[] {
  const found: { name: string; line: number; lines: number }[] = [];
  const visit = (node: ts.Node): void => {
    if (ts.isFunctionLike(node) && "body" in node && node.body) {
      const start = file.getLineAndCharacterOfPosition(node.getStart(file)).line;
      const end = file.getLineAndCharacterOfPosition(node.getEnd()).line;
      found.push({ name: nameOf(node, file), line: start + 1, lines: end - start + 1 });
    }
    ts.forEachChild(node, visit);
  };
  visit(file);
  return found;
}

describe("function length", () => {
  it("measures a function from its first line to its last", () => {
    const file = ts.createSourceFile(
      "x.tsx",
      "function A() {\n  const f = () => {\n    return 1;\n  };\n  return <p>{f()}</p>;\n}\n",
      ts.ScriptTarget.Latest,
      true,
      ts.ScriptKind.TSX,
    );
    expect(functionLengths(file)).toEqual([
      { name: "A", line: 1, lines: 6 },
      { name: "f", line: 2, lines: 3 },
    ]);
  });

  it(`keeps every function of src/ to at most ${MAX_LINES} lines`, () => {
    const files = sourceFiles();
    expect(files.length).toBeGreaterThan(50);
    const tooLong = files.flatMap((path) =>
      functionLengths(parse(path))
        .filter((f) => f.lines > MAX_LINES)
        .map((f) => `${relative(SRC, path)}:${f.line} ${f.name} (${f.lines} lines)`),
    );
    expect(tooLong).toEqual([]);
  });
});
