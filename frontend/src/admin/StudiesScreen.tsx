/** The studies list and the form that creates a study from a protocol. */
import { useCallback, useEffect, useState } from "react";
import type { ProtocolFile, StudyPublic } from "../api";
import { type AdminContext, type ApiCall, useApi, usePolling } from "./context";
import { formatTime } from "./format";

export function StudiesScreen({ ctx }: { ctx: AdminContext }) {
  const load = useCallback<ApiCall<StudyPublic[]>>((api) => api.studies(), []);
  const { data: studies, error, reload } = usePolling(ctx, load, 10_000);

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
        <table className="data-table" data-testid="studies-table">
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
                  </a>
                </td>
                <td>{s.protocol_name}</td>
                <td>{s.n_participants}</td>
                <td>{formatTime(s.created_at)}</td>
              </tr>
            ))}
          </tbody>
        </table>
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
  const [busy, setBusy] = useState(false);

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

  const selectedProtocol = protocols?.find((p) => p.file === file) ?? null;

  const submit = async (): Promise<void> => {
    const protocol = source === "file" ? file.trim() : yaml;
    if (!protocol.trim()) {
      setError({
        message: source === "file" ? "Choose a protocol file." : "Paste a protocol.",
        problems: [],
      });
      return;
    }
    setBusy(true);
    setError(null);
    const study = await run((api) =>
      api.createStudy({ protocol, name: name.trim() || defaultName(protocol, source) }),
    );
    setBusy(false);
    if (study) onCreated(study);
  };

  return (
    <section className="card" aria-labelledby="create-title">
      <h2 id="create-title">Create a study</h2>
      <form
        className="create-study"
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
      >
        <fieldset className="inline-radios">
          <legend>Protocol</legend>
          <label>
            <input
              type="radio"
              name="source"
              checked={source === "file"}
              onChange={() => setSource("file")}
            />{" "}
            A file in <code>study_protocols/</code>
          </label>
          <label>
            <input
              type="radio"
              name="source"
              checked={source === "yaml"}
              onChange={() => setSource("yaml")}
              data-testid="protocol-source-yaml"
            />{" "}
            Paste YAML
          </label>
        </fieldset>
        {source === "file" ? (
          <div className="field">
            <label htmlFor="protocol-file">Protocol file</label>
            {protocols && protocols.length > 0 ? (
              <select
                id="protocol-file"
                value={file}
                onChange={(e) => setFile(e.target.value)}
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
                onChange={(e) => setFile(e.target.value)}
                data-testid="protocol-file"
              />
            )}
            {listError && (
              <p className="hint">
                The protocol files could not be listed ({listError.message}); type a file name
                instead.
              </p>
            )}
            {selectedProtocol?.error && (
              <p className="error" data-testid="protocol-file-error">
                {selectedProtocol.error}
              </p>
            )}
            {selectedProtocol?.description && !selectedProtocol.error && (
              <p className="hint">{selectedProtocol.description}</p>
            )}
          </div>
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
            onChange={(e) => setName(e.target.value)}
            placeholder="e.g. Pilot, lab 2, March"
            data-testid="study-name"
          />
        </div>
        {error && (
          <div className="error" role="alert" data-testid="create-error">
            {/* With a list of problems, the first line of the message is its heading. */}
            <p>{error.problems.length > 0 ? error.message.split("\n")[0] : error.message}</p>
            {error.problems.length > 0 && (
              <ul className="problems">
                {error.problems.map((p, i) => (
                  <li key={i}>
                    {p.path && <code>{p.path}</code>} {p.message}
                  </li>
                ))}
              </ul>
            )}
          </div>
        )}
        <button type="submit" className="primary" data-testid="create-study" disabled={busy}>
          {busy ? "Creating…" : "Create study"}
        </button>
      </form>
    </section>
  );
}

function defaultName(protocol: string, source: "file" | "yaml"): string {
  if (source === "file") return protocol.replace(/\.ya?ml$/, "");
  const m = /^name:\s*(\S+)/m.exec(protocol);
  return m?.[1] ?? "New study";
}
