/** The studies list and the form that creates a study from a protocol. */
import { useCallback, useEffect, useState } from "react";
import { ApiError, type ProtocolFile, type ProtocolValidation, type StudyPublic } from "../api";
import { Confirm } from "../components/Confirm";
import {
  type ProtocolProblemLike,
  problemField,
  problemPlace,
  sortProblems,
} from "../lib/protocolProblems";
import {
  type AdminContext,
  type ApiCall,
  type RequestError,
  failureOf,
  useApi,
  usePolling,
} from "./context";
import { formatTime } from "./format";

export function StudiesScreen({ ctx }: { ctx: AdminContext }) {
  const load = useCallback<ApiCall<StudyPublic[]>>((api) => api.studies(), []);
  const { data: studies, error, reload } = usePolling(ctx, load, 10_000);
  useEffect(() => {
    document.title = "Studies · PrefLab dashboard";
  }, []);

  return (
    <main className="page wide" data-step="admin-studies">
      <h1>Studies</h1>
      {error && (
        <p className="error" role="alert">
          The studies could not be loaded: {error}
        </p>
      )}
      {studies === null ? (
        <p aria-busy="true">Loading…</p>
      ) : studies.length === 0 ? (
        <p>No studies yet. Create the first one below.</p>
      ) : (
        <>
          <StudyTable
            ctx={ctx}
            studies={studies.filter((s) => !s.archived_at)}
            testId="studies-table"
          />
          {studies.some((s) => s.archived_at) && (
            <details className="archived-studies">
              <summary>Archived studies ({studies.filter((s) => s.archived_at).length})</summary>
              <StudyTable
                ctx={ctx}
                studies={studies.filter((s) => s.archived_at)}
                testId="archived-studies-table"
              />
            </details>
          )}
        </>
      )}
      <CreateStudy
        ctx={ctx}
        onCreated={(study) => {
          reload();
          ctx.navigate({ name: "study", study_id: String(study.id) });
        }}
      />
    </main>
  );
}

/** Problems of a protocol, one per line, each with its line and column in the file. */
export function ProtocolProblems({
  problems,
  testId,
}: {
  problems: ProtocolProblemLike[];
  testId: string;
}) {
  return (
    <ul className="problems" data-testid={testId}>
      {sortProblems(problems).map((p, i) => {
        const place = problemPlace(p);
        const field = problemField(p);
        return (
          <li key={i} data-line={p.line ?? ""}>
            {place && <span className="problem-place">{place}</span>}
            {field && <code>{field}</code>} {p.message}
          </li>
        );
      })}
    </ul>
  );
}

function StudyTable({
  ctx,
  studies,
  testId,
}: {
  ctx: AdminContext;
  studies: StudyPublic[];
  testId: string;
}) {
  if (studies.length === 0) return <p>Every study is archived.</p>;
  return (
    <table className="data-table" data-testid={testId}>
      <thead>
        <tr>
          <th scope="col">Study</th>
          <th scope="col">Protocol</th>
          <th scope="col">Participants</th>
          <th scope="col">Created</th>
        </tr>
      </thead>
      <tbody>
        {studies.map((s) => (
          <tr key={s.id} data-study-id={s.id}>
            <td>
              <a
                href={`/admin/studies/${s.id}`}
                onClick={(e) => {
                  e.preventDefault();
                  ctx.navigate({ name: "study", study_id: String(s.id) });
                }}
              >
                {s.name}
              </a>{" "}
              <span className="hint">#{s.id}</span>
            </td>
            <td>{s.protocol_name}</td>
            <td>{s.n_participants}</td>
            <td>{formatTime(s.created_at)}</td>
          </tr>
        ))}
      </tbody>
    </table>
  );
}

function CreateStudy({
  ctx,
  onCreated,
}: {
  ctx: AdminContext;
  onCreated: (s: StudyPublic) => void;
}) {
  const { run, error, setError } = useApi(ctx);
  const { run: listProtocols, error: listError } = useApi(ctx);
  const [protocols, setProtocols] = useState<ProtocolFile[] | null>(null);
  const [source, setSource] = useState<"file" | "yaml">("file");
  const [file, setFile] = useState("");
  const [yaml, setYaml] = useState("");
  const [name, setName] = useState("");
  const [busy, setBusy] = useState<"validate" | "create" | null>(null);
  const [validation, setValidation] = useState<{ of: string; result: ProtocolValidation } | null>(
    null,
  );
  // A 409 for the name: the question, until answered or the name changes.
  const [sameName, setSameName] = useState<string | null>(null);

  useEffect(() => {
    let cancelled = false;
    void listProtocols((api) => api.protocols()).then((list) => {
      if (cancelled) return;
      // Without the list, a file name can still be typed.
      setProtocols(list ?? []);
      const usable = list?.find((p) => !p.error) ?? list?.[0];
      if (usable) setFile((f) => f || usable.file);
    });
    return () => {
      cancelled = true;
    };
  }, [listProtocols]);

  // The folder the server reads protocol files from, as it says (the validation says it too).
  const folder = protocols?.[0]?.directory ?? validation?.result.protocols_dir ?? null;
  const protocol = source === "file" ? file.trim() : yaml;
  // A validation shown is of the protocol as it was then; an edit makes it stale.
  const shown = validation && validation.of === `${source}\n${protocol}` ? validation.result : null;

  const missing = (): boolean => {
    if (protocol.trim()) return false;
    setError({
      message: source === "file" ? "Choose a protocol file." : "Paste a protocol.",
      problems: [],
    });
    return true;
  };

  const validate = async (): Promise<void> => {
    if (missing()) return;
    setBusy("validate");
    setError(null);
    const result = await run((api) => api.validateProtocol({ protocol }));
    setBusy(null);
    if (result) setValidation({ of: `${source}\n${protocol}`, result });
  };

  const create = async (allowSameName: boolean): Promise<void> => {
    if (missing()) return;
    const studyName = name.trim() || defaultName(protocol, source);
    setBusy("create");
    setError(null);
    setSameName(null);
    try {
      const study = await ctx.api.createStudy({
        protocol,
        name: studyName,
        refuse_duplicate_name: !allowSameName,
      });
      onCreated(study);
    } catch (e) {
      if (e instanceof ApiError && e.status === 409) {
        setSameName(e.message);
      } else {
        setError(failureOf(e, ctx));
      }
    } finally {
      setBusy(null);
    }
  };

  return (
    <section className="card" aria-labelledby="create-title">
      <h2 id="create-title">Create a study</h2>
      <form
        className="create-study"
        onSubmit={(e) => {
          e.preventDefault();
          void create(false);
        }}
      >
        <ProtocolSourceChoice source={source} folder={folder} onChange={setSource} />
        {source === "file" ? (
          <ProtocolFileField
            protocols={protocols}
            file={file}
            onChange={setFile}
            listError={listError}
            validated={shown !== null}
          />
        ) : (
          <div className="field">
            <label htmlFor="protocol-yaml">Protocol (YAML)</label>
            <textarea
              id="protocol-yaml"
              rows={14}
              spellCheck={false}
              value={yaml}
              onChange={(e) => setYaml(e.target.value)}
              data-testid="protocol-yaml"
            />
          </div>
        )}
        <div className="field">
          <label htmlFor="study-name">Study name</label>
          <input
            id="study-name"
            value={name}
            onChange={(e) => {
              setName(e.target.value);
              setSameName(null);
            }}
            placeholder="e.g. Pilot, lab 2, March"
            data-testid="study-name"
          />
        </div>
        {shown && <ValidationResult result={shown} />}
        {error && (
          <div className="error" role="alert" data-testid="create-error">
            {/* With a list of problems, the first line of the message is its heading. */}
            <p>{error.problems.length > 0 ? error.message.split("\n")[0] : error.message}</p>
            {error.problems.length > 0 && (
              <ProtocolProblems problems={error.problems} testId="create-problems" />
            )}
          </div>
        )}
        {sameName ? (
          <Confirm
            id="same-name"
            question="Another study already has this name."
            backLabel="Choose another name"
            onBack={() => {
              setSameName(null);
              document.getElementById("study-name")?.focus();
            }}
            confirmLabel="Create it anyway"
            confirmTestId="create-same-name"
            disabled={busy !== null}
            onConfirm={() => void create(true)}
          >
            <span data-testid="same-name-message">{sameName}.</span> Two studies of one name are
            told apart by their ids only.
          </Confirm>
        ) : (
          <div className="row-buttons">
            <button
              type="button"
              className="secondary"
              data-testid="validate-protocol"
              disabled={busy !== null}
              onClick={() => void validate()}
            >
              {busy === "validate" ? "Validating…" : "Validate"}
            </button>
            <button
              type="submit"
              className="primary"
              data-testid="create-study"
              disabled={busy !== null}
            >
              {busy === "create" ? "Creating…" : "Create study"}
            </button>
          </div>
        )}
      </form>
    </section>
  );
}

/** Where the protocol comes from: a file in the server's protocols folder, or pasted YAML. */
function ProtocolSourceChoice({
  source,
  folder,
  onChange,
}: {
  source: "file" | "yaml";
  /** The folder the server reads protocol files from, once it has said. */
  folder: string | null;
  onChange: (source: "file" | "yaml") => void;
}) {
  return (
    <fieldset className="inline-radios">
      <legend>Protocol</legend>
      <label>
        <input
          type="radio"
          name="source"
          checked={source === "file"}
          onChange={() => onChange("file")}
        />{" "}
        A file in{" "}
        {folder ? (
          <code data-testid="protocols-dir">{folder}</code>
        ) : (
          "the server's protocols folder"
        )}
      </label>
      <label>
        <input
          type="radio"
          name="source"
          checked={source === "yaml"}
          onChange={() => onChange("yaml")}
          data-testid="protocol-source-yaml"
        />{" "}
        Paste YAML
      </label>
    </fieldset>
  );
}

/**
 * The protocol file: chosen from the server's list (while it loads, a disabled list), or
 * typed when there is no list; with what the list says of the file chosen.
 */
function ProtocolFileField({
  protocols,
  file,
  onChange,
  listError,
  validated,
}: {
  protocols: ProtocolFile[] | null;
  file: string;
  onChange: (file: string) => void;
  listError: RequestError | null;
  /** A validation of it is shown (which says more than the list's error). */
  validated: boolean;
}) {
  const selectedProtocol = protocols?.find((p) => p.file === file) ?? null;
  return (
    <div className="field">
      <label htmlFor="protocol-file">Protocol file</label>
      {protocols === null ? (
        <select id="protocol-file" disabled data-testid="protocol-file">
          <option>Loading the protocol files…</option>
        </select>
      ) : protocols.length > 0 ? (
        <select
          id="protocol-file"
          value={file}
          onChange={(e) => onChange(e.target.value)}
          data-testid="protocol-file"
        >
          {protocols.map((p) => (
            <option key={p.file} value={p.file}>
              {p.file}
              {p.title ? ` — ${p.title}` : ""}
              {p.error ? " (cannot be used now)" : ""}
            </option>
          ))}
        </select>
      ) : (
        <input
          id="protocol-file"
          value={file}
          placeholder="quick-pilot.yaml"
          onChange={(e) => onChange(e.target.value)}
          data-testid="protocol-file"
        />
      )}
      {listError && (
        <p className="hint">
          The protocol files could not be listed ({listError.message}); type a file name instead.
        </p>
      )}
      {protocols && protocols.length === 0 && !listError && (
        <p className="hint">
          The protocols folder has no .yaml files; type a file name or paste YAML.
        </p>
      )}
      {selectedProtocol?.error && !validated && (
        <p className="error" data-testid="protocol-file-error">
          {selectedProtocol.error}
        </p>
      )}
      {selectedProtocol?.description && !selectedProtocol.error && (
        <p className="hint">{selectedProtocol.description}</p>
      )}
    </div>
  );
}

/** What POST /protocols/validate found: every problem, or the design and its warnings. */
function ValidationResult({ result }: { result: ProtocolValidation }) {
  if (!result.ok) {
    return (
      <div className="error" role="alert" data-testid="validation-result" data-ok="false">
        <p>
          <code>{result.source}</code> has {result.problems.length} problem
          {result.problems.length === 1 ? "" : "s"}:
        </p>
        <ProtocolProblems problems={result.problems} testId="validation-problems" />
      </div>
    );
  }
  return (
    <div className="validation-ok" role="status" data-testid="validation-result" data-ok="true">
      <p>
        <strong className="status-good">
          <code>{result.source}</code> is valid.
        </strong>{" "}
        The design:
      </p>
      <ul data-testid="design-summary">
        {result.design.map((line, i) => (
          <li key={i}>{line}</li>
        ))}
      </ul>
      {result.warnings.length > 0 && (
        <>
          <p className="status-bad">
            <strong>Warnings</strong> (a factor tied to a trial position):
          </p>
          <ul data-testid="design-warnings">
            {result.warnings.map((line, i) => (
              <li key={i}>{line}</li>
            ))}
          </ul>
        </>
      )}
    </div>
  );
}

function defaultName(protocol: string, source: "file" | "yaml"): string {
  if (source === "file") return protocol.replace(/\.ya?ml$/, "");
  const m = /^name:\s*(\S+)/m.exec(protocol);
  return m?.[1] ?? "New study";
}
