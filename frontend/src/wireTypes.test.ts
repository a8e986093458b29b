/**
 * Every shape on the wire is the generated one (src/generated/openapi.ts, from the server's
 * OpenAPI document): a type written again by hand drifts from the server's without a
 * compile error. So no source declares a type under a schema's name, nor one with exactly
 * a schema's fields; take it from ./api (`StimulusOut`, `components["schemas"][...]`).
 */
import { readFileSync, readdirSync } from "node:fs";
import { join, relative } from "node:path";
import { fileURLToPath } from "node:url";
import ts from "typescript";
import { describe, expect, it } from "vitest";

const SRC = fileURLToPath(new URL(".", import.meta.url));
const GENERATED = join(SRC, "generated", "openapi.ts");

function sourceFiles(dir: string = SRC): string[] {
  return readdirSync(dir, { withFileTypes: true }).flatMap((entry) => {
    const path = join(dir, entry.name);
    if (entry.isDirectory()) return entry.name === "generated" ? [] : sourceFiles(path);
    return /\.tsx?$/.test(entry.name) && !entry.name.endsWith(".test.ts") ? [path] : [];
  });
}

function parse(path: string): ts.SourceFile {
  const kind = path.endsWith(".tsx") ? ts.ScriptKind.TSX : ts.ScriptKind.TS;
  return ts.createSourceFile(path, readFileSync(path, "utf8"), ts.ScriptTarget.Latest, true, kind);
}

function memberName(member: ts.TypeElement, file: ts.SourceFile): string | null {
  if (!member.name) return null;
  return ts.isStringLiteral(member.name) ? member.name.text : member.name.getText(file);
}

/** The generated schemas: each name, with its field names when it is an object. */
function schemas(): Map<string, string[]> {
  const file = parse(GENERATED);
  const found = new Map<string, string[]>();
  const components = file.statements.find(
    (s): s is ts.InterfaceDeclaration =>
      ts.isInterfaceDeclaration(s) && s.name.text === "components",
  );
  const member = components?.members.find((m) => memberName(m, file) === "schemas");
  if (!member || !ts.isPropertySignature(member) || !member.type) return found;
  if (!ts.isTypeLiteralNode(member.type)) return found;
  for (const schema of member.type.members) {
    const name = memberName(schema, file);
    if (!name || !ts.isPropertySignature(schema)) continue;
    const type = schema.type;
    const fields =
      type && ts.isTypeLiteralNode(type)
        ? type.members.map((m) => memberName(m, file)).filter((n): n is string => n !== null)
        : [];
    found.set(name, fields.sort());
  }
  return found;
}

/** The types a file declares: name, line and field names (for an object type). */
function declaredTypes(file: ts.SourceFile): { name: string; line: number; fields: string[] }[] {
  const found: { name: string; line: number; fields: string[] }[] = [];
  const fieldsOf = (members: readonly ts.TypeElement[]): string[] =>
    members.map((m) => memberName(m, file)).filter((n): n is string => n !== null);
  const visit = (node: ts.Node): void => {
    const line = (): number => file.getLineAndCharacterOfPosition(node.getStart(file)).line + 1;
    if (ts.isInterfaceDeclaration(node)) {
      found.push({ name: node.name.text, line: line(), fields: fieldsOf(node.members).sort() });
    } else if (ts.isTypeAliasDeclaration(node)) {
      const fields = ts.isTypeLiteralNode(node.type) ? fieldsOf(node.type.members) : [];
      found.push({ name: node.name.text, line: line(), fields: fields.sort() });
    } else if (ts.isEnumDeclaration(node) || ts.isClassDeclaration(node)) {
      if (node.name) found.push({ name: node.name.text, line: line(), fields: [] });
    }
    ts.forEachChild(node, visit);
  };
  visit(file);
  return found;
}

describe("wire types", () => {
  const known = schemas();

  it("reads the schemas of the generated file", () => {
    expect(known.size).toBeGreaterThan(50);
    expect(known.get("StimulusOut")).toContain("renderer");
    expect(known.has("StimulusKind")).toBe(true);
  });

  it("are never declared again by hand", () => {
    // Object schemas of a few fields (say `{ path, message }`) are too common to tell apart.
    const shapes = new Map(
      [...known].filter(([, fields]) => fields.length >= 4).map(([name, f]) => [f.join(","), name]),
    );
    const redeclared = sourceFiles().flatMap((path) =>
      declaredTypes(parse(path)).flatMap((t) => {
        const where = `${relative(SRC, path)}:${t.line} ${t.name}`;
        if (known.has(t.name)) return [`${where} has the name of the schema ${t.name}`];
        const same = shapes.get(t.fields.join(","));
        return same ? [`${where} has the fields of the schema ${same}`] : [];
      }),
    );
    expect(redeclared).toEqual([]);
  });
});
