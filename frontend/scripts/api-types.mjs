#!/usr/bin/env node
/**
 * Generate src/generated/openapi.ts, the TypeScript types of both APIs, from
 * the study server's OpenAPI document with openapi-typescript. The file is the
 * generator's output as it is (prettier leaves src/generated/ alone).
 *
 *   node scripts/api-types.mjs              write the file
 *   node scripts/api-types.mjs --check      fail, showing the difference, when it is stale
 *   ... --from FILE                         read the document from FILE ("-": stdin)
 *
 * Without --from the document comes from `preflab openapi` (the virtual
 * environment's command, or $PREFLAB), which builds the app without serving.
 */
import { execFile, spawnSync } from "node:child_process";
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, relative, resolve } from "node:path";
import { fileURLToPath } from "node:url";

const FRONTEND = resolve(dirname(fileURLToPath(import.meta.url)), "..");
const REPO = resolve(FRONTEND, "..");
const TARGET = join(FRONTEND, "src", "generated", "openapi.ts");
const NAME = relative(REPO, TARGET);
const REGENERATE = "`make api-types` (or `cd frontend && npm run generate:api`)";

function fail(message) {
  process.stderr.write(`error: ${message}\n`);
  process.exit(1);
}

function parseArgs(argv) {
  const args = { check: false, from: null };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === "--check") args.check = true;
    else if (argv[i] === "--from" && i + 1 < argv.length) args.from = argv[++i];
    else fail(`unknown argument ${JSON.stringify(argv[i])} (use --check, --from FILE)`);
  }
  return args;
}

/** The document's text and where it came from. */
function readDocument(from) {
  if (from === "-") return Promise.resolve([readFileSync(0, "utf8"), "standard input"]);
  if (from) return Promise.resolve([readFileSync(from, "utf8"), from]);
  const preflab = process.env.PREFLAB ?? join(REPO, ".venv", "bin", "preflab");
  return new Promise((done) => {
    execFile(preflab, ["openapi"], { maxBuffer: 64 << 20 }, (error, stdout, stderr) => {
      if (error) {
        fail(
          `\`${preflab} openapi\` did not run (${error.message.split("\n")[0]}).` +
            ` Create the environment with \`make python-env\` or set PREFLAB.\n${stderr}`,
        );
      }
      done([stdout, "`preflab openapi`"]);
    });
  });
}

/** A unified diff of the committed file against the expected text (diffutils). */
function difference(expected) {
  const dir = mkdtempSync(join(tmpdir(), "preflab-api-types-"));
  try {
    const fresh = join(dir, "openapi.ts");
    writeFileSync(fresh, expected);
    const labels = ["--label", `${NAME} (committed)`, "--label", `${NAME} (from the schema)`];
    const run = spawnSync("diff", ["-u", ...labels, TARGET, fresh], {
      encoding: "utf8",
      maxBuffer: 64 << 20,
    });
    if (run.error) return "(diff is not installed: no line-by-line difference to show)";
    const lines = run.stdout.split("\n");
    const limit = 200;
    return lines.length > limit
      ? [...lines.slice(0, limit), `... (${lines.length - limit} more lines)`].join("\n")
      : run.stdout;
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
}

const args = parseArgs(process.argv.slice(2));
// Building the app (Python) and loading the generator (TypeScript's compiler)
// take a few seconds each, so they overlap.
const [[text, source], { default: openapiTS, COMMENT_HEADER, astToString }] = await Promise.all([
  readDocument(args.from),
  import("openapi-typescript"),
]);
let spec;
try {
  spec = JSON.parse(text);
} catch (error) {
  fail(`the OpenAPI document from ${source} is not JSON: ${error.message}`);
}
const ast = await openapiTS(spec, {
  // Runtime arrays of the enums (step names, play kinds, export tables) and
  // one exported type per schema, named as in Python.
  enumValues: true,
  // A request field with a default may be left out (the generator's own default
  // would make every such field required).
  defaultNonNullable: false,
  rootTypes: true,
  rootTypesNoSchemaPrefix: true,
  rootTypesKeepCasing: true,
  silent: true,
});
const expected =
  COMMENT_HEADER.trimEnd() +
  "\n// The study server's API (participant v1 and researcher), from its OpenAPI document.\n" +
  `// Regenerate with ${REGENERATE}.\n\n` +
  astToString(ast);

if (args.check) {
  const committed = existsSync(TARGET) ? readFileSync(TARGET, "utf8") : null;
  if (committed === expected) process.exit(0);
  process.stderr.write(
    committed === null
      ? `error: ${NAME} is missing.\n`
      : `error: ${NAME} does not match the server's OpenAPI document:\n\n${difference(expected)}\n`,
  );
  process.stderr.write(`Regenerate it with ${REGENERATE} and commit it.\n`);
  process.exit(1);
}
mkdirSync(dirname(TARGET), { recursive: true });
writeFileSync(TARGET, expected);
process.stdout.write(`wrote ${NAME}\n`);
