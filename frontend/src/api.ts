/**
 * The typed client of the study server: the participant API v1 and the
 * researcher API. This is the one place that knows paths and headers; the
 * paths, bodies and answers are typed by the server's OpenAPI document (a
 * path that is not in it does not compile), and the names stay snake_case end
 * to end, the same as in Python, so nothing is renamed here either.
 */

import {
  pathsApiV1StudiesStudy_idExportTableCsvGetParametersPathTableValues as exportTableValues,
  type ClientEventIn,
  type ClientEventOut,
  type DeviceCheckIn,
  type DomainPublic,
  type EventBatchOut,
  type Enrolment,
  type EnrolmentStatus,
  type Exclusion,
  type ParticipantPublic,
  type ParticipantsCreate,
  type paths,
  type PlayIn,
  type PredictedBestOut,
  type ProtocolFile,
  type ProtocolIn,
  type ProtocolValidation,
  type RankingIn,
  type SessionDocument,
  type StudyCreate,
  type StudyDetail,
  type StudyPublic,
  type StudyAnalysis,
  type StudySummary,
  type SurveyIn,
  type Timeline,
  type ViewEventIn,
  type WithdrawalOut,
  type WithdrawIn,
} from "./generated/openapi";

// Every shape on the wire comes from the server's OpenAPI document
// (src/generated/openapi.ts, regenerated with `make api-types`), under the
// names of the Python schemas.
export type * from "./generated/openapi";

/** A play names its item by candidate id or by trajectory id (the server needs one). */
export type PlayEvent = PlayIn & ({ candidate_id: string } | { trajectory_id: number });

/** An event of the clip player the participant app holds and sends in batches. */
export type ClipEvent = { play: PlayIn & { client_event_id: string } } | { view: ViewEventIn };

/** The tables of the study export, in the export's order. */
export const EXPORT_TABLES = exportTableValues;
export type ExportTable = (typeof EXPORT_TABLES)[number];

// ------------------------------------------------------------ typed operations

type Method = "get" | "post" | "put";

/** The paths of the schema that have a `method` operation. */
export type PathWith<M extends Method> = {
  [P in keyof paths]: paths[P][M] extends { responses: unknown } ? P : never;
}[keyof paths];

type Operation<P extends keyof paths, M extends Method> = Extract<
  paths[P][M],
  { responses: unknown }
>;

type JsonOf<R> = R extends { content: { "application/json": infer T } } ? T : never;

/** What an operation answers with: the JSON of its 200 (or 201) response. */
export type Answer<P extends keyof paths, M extends Method> =
  Operation<P, M> extends { responses: { 200: infer R } }
    ? JsonOf<R>
    : Operation<P, M> extends { responses: { 201: infer R } }
      ? JsonOf<R>
      : never;

/** The JSON body an operation takes, as arguments: none when it takes none. */
export type BodyArgs<P extends keyof paths, M extends Method> =
  Operation<P, M> extends { requestBody: { content: { "application/json": infer B } } }
    ? [body: B]
    : [];

/** An operation's path parameters; ids may come as the strings of a page's route. */
export type PathParams<P extends keyof paths, M extends Method> =
  Operation<P, M> extends { parameters: { path: infer A } }
    ? { [K in keyof A]: string | number }
    : Record<string, never>;

/** A path template of the schema with its parameters filled in (each URL-encoded). */
function fill(template: string, params: Record<string, string | number>): string {
  return template.replace(/\{(\w+)\}/g, (_, name: string) =>
    encodeURIComponent(String(params[name])),
  );
}

/** Choices of the live analysis; each one left out follows the study's protocol. */
export type AnalysisOptions = NonNullable<
  paths["/api/v1/studies/{study_id}/analysis"]["get"]["parameters"]["query"]
>;

/** Whose data the live summary shows. */
export type SummaryOptions = NonNullable<
  paths["/api/v1/studies/{study_id}/summary"]["get"]["parameters"]["query"]
>;

function analysisQuery(options: AnalysisOptions | SummaryOptions): string {
  const query = new URLSearchParams();
  for (const [key, value] of Object.entries(options)) {
    if (value !== undefined && value !== null) query.set(key, String(value));
  }
  const text = query.toString();
  return text ? `?${text}` : "";
}

// ---------------------------------------------------------------------- errors

/**
 * One problem reported by the server, with the path of the field it concerns (may be empty)
 * and, for a protocol file, the 1-based line and column it is at (null when unknown).
 */
export interface FieldProblem {
  path: string;
  message: string;
  line?: number | null;
  column?: number | null;
}

/** The server answered with an error status. */
export class ApiError extends Error {
  override name = "ApiError";
  constructor(
    readonly status: number,
    message: string,
    readonly problems: FieldProblem[],
    readonly body: unknown,
  ) {
    super(message);
  }
}

/** The request never got an answer (offline, server down, or a gateway error). */
export class NetworkError extends Error {
  override name = "NetworkError";
}

/** Worth retrying with the same body: the server may not have seen the request. */
export function isRetryable(error: unknown): boolean {
  if (error instanceof NetworkError) return true;
  return error instanceof ApiError && [502, 503, 504].includes(error.status);
}

function pathOf(loc: unknown): string {
  if (!Array.isArray(loc)) return typeof loc === "string" ? loc : "";
  // FastAPI prefixes request-validation locations with where the value came from.
  const parts = loc[0] === "body" || loc[0] === "query" || loc[0] === "path" ? loc.slice(1) : loc;
  return parts.map(String).join(".");
}

/**
 * Read the problems out of an error body. The server's own errors carry
 * `{"detail": "...", "errors": [{"loc"|"path", "msg"|"message"}]}`;
 * FastAPI's request validation gives `{"detail": [{"loc", "msg"}]}`.
 */
export function parseProblems(body: unknown): { message: string; problems: FieldProblem[] } {
  if (typeof body !== "object" || body === null) {
    return { message: typeof body === "string" && body ? body : "", problems: [] };
  }
  const record = body as Record<string, unknown>;
  const list: unknown[] = Array.isArray(record.problems)
    ? record.problems
    : Array.isArray(record.errors)
      ? record.errors
      : Array.isArray(record.detail)
        ? record.detail
        : [];
  const problems = list.flatMap((entry): FieldProblem[] => {
    if (typeof entry !== "object" || entry === null) return [];
    const e = entry as Record<string, unknown>;
    const message = String(e.msg ?? e.message ?? "");
    const problem: FieldProblem = { path: pathOf(e.loc ?? e.path ?? e.field), message };
    if (typeof e.line === "number") problem.line = e.line;
    if (typeof e.column === "number") problem.column = e.column;
    return [problem];
  });
  let message = typeof record.detail === "string" ? record.detail : "";
  if (!message && typeof record.message === "string") message = record.message;
  if (!message && problems.length > 0) {
    message = problems.map((p) => (p.path ? `${p.path}: ${p.message}` : p.message)).join("; ");
  }
  return { message, problems };
}

// ------------------------------------------------------------------- transport

export type Fetch = (input: string, init?: RequestInit) => Promise<Response>;

interface RequestOptions {
  method?: "GET" | "POST" | "PUT" | "DELETE";
  body?: unknown;
  headers: Record<string, string>;
  signal?: AbortSignal;
  /** Let the request outlive the page (sent as the page is hidden or unloaded). */
  keepalive?: boolean;
}

async function request(fetchFn: Fetch, path: string, options: RequestOptions): Promise<Response> {
  const headers: Record<string, string> = { Accept: "application/json", ...options.headers };
  const init: RequestInit = { method: options.method ?? "GET", headers, cache: "no-store" };
  if (options.body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(options.body);
  }
  if (options.signal) init.signal = options.signal;
  if (options.keepalive) init.keepalive = true;
  let response: Response;
  try {
    response = await fetchFn(path, init);
  } catch (error) {
    if (error instanceof DOMException && error.name === "AbortError") throw error;
    throw new NetworkError(`no answer from the server for ${init.method} ${path}`);
  }
  if (!response.ok) {
    let body: unknown = null;
    const text = await response.text().catch(() => "");
    try {
      body = text ? JSON.parse(text) : null;
    } catch {
      body = text;
    }
    const { message, problems } = parseProblems(body);
    throw new ApiError(
      response.status,
      message || `${init.method} ${path} failed with HTTP ${response.status}`,
      problems,
      body,
    );
  }
  return response;
}

async function json<T>(fetchFn: Fetch, path: string, options: RequestOptions): Promise<T> {
  const response = await request(fetchFn, path, options);
  if (response.status === 204) return undefined as T;
  const text = await response.text();
  return (text ? JSON.parse(text) : undefined) as T;
}

const defaultFetch: Fetch = (input, init) => globalThis.fetch(input, init);

// ----------------------------------------------------------- participant client

export class ParticipantApi {
  private readonly headers: Record<string, string>;

  constructor(
    readonly token: string,
    private readonly fetchFn: Fetch = defaultFetch,
  ) {
    this.headers = { "X-Participant-Token": token };
  }

  private get<P extends PathWith<"get">>(path: P): Promise<Answer<P, "get">> {
    return json(this.fetchFn, path, { headers: this.headers });
  }

  private post<P extends PathWith<"post">>(
    path: P,
    ...body: BodyArgs<P, "post">
  ): Promise<Answer<P, "post">> {
    return json(this.fetchFn, path, { method: "POST", body: body[0] ?? {}, headers: this.headers });
  }

  /** A POST that outlives the page: it still arrives when sent as the page is hidden. */
  private postKeepalive<P extends PathWith<"post">>(
    path: P,
    ...body: BodyArgs<P, "post">
  ): Promise<Answer<P, "post">> {
    return json(this.fetchFn, path, {
      method: "POST",
      body: body[0] ?? {},
      headers: this.headers,
      keepalive: true,
    });
  }

  session(): Promise<SessionDocument> {
    return this.get("/api/v1/session");
  }

  consent(agree: boolean): Promise<SessionDocument> {
    return this.post("/api/v1/session/consent", { agree });
  }

  instructionsDone(): Promise<SessionDocument> {
    return this.post("/api/v1/session/instructions/done");
  }

  submitRanking(body: RankingIn): Promise<SessionDocument> {
    return this.post("/api/v1/session/rankings", body);
  }

  logClientEvent(event: ClientEventIn): Promise<ClientEventOut> {
    return this.post("/api/v1/session/client-events", event);
  }

  /**
   * Plays and viewing records held together (lib/retry.ts's `EventBatch`) and stored in
   * one transaction. Each event's `client_event_id` makes a resend harmless. Sent with
   * `keepalive`, so a batch sent as the page is hidden still arrives.
   */
  logEvents(events: ClipEvent[]): Promise<EventBatchOut> {
    const plays: PlayIn[] = [];
    const views: ViewEventIn[] = [];
    for (const e of events) {
      if ("play" in e) plays.push(e.play);
      else views.push(e.view);
    }
    return this.postKeepalive("/api/v1/session/events", { plays, views });
  }

  /** What the device screen found; the server decides (and says why not). */
  checkDevice(report: DeviceCheckIn): Promise<SessionDocument> {
    return this.post("/api/v1/session/device-check", report);
  }

  answerComprehension(answers: Record<string, string>): Promise<SessionDocument> {
    return this.post("/api/v1/session/comprehension", { answers });
  }

  answerSurvey(body: SurveyIn): Promise<SessionDocument> {
    return this.post("/api/v1/session/survey", body);
  }

  setFavorite(candidateId: string | null): Promise<SessionDocument> {
    return this.post("/api/v1/session/favorite", { candidate_id: candidateId });
  }

  predictedBest(): Promise<PredictedBestOut> {
    return this.get("/api/v1/session/predicted-best");
  }

  finishTrial(): Promise<SessionDocument> {
    return this.post("/api/v1/session/finish-trial");
  }

  submitQuestionnaire(answers: Record<string, number>): Promise<SessionDocument> {
    return this.post("/api/v1/session/questionnaire", { answers });
  }

  submitBlockRanking(ranking: string[]): Promise<SessionDocument> {
    return this.post("/api/v1/session/block-ranking", { ranking });
  }
}

// ------------------------------------------------------------ researcher client

export class ResearcherApi {
  private readonly headers: Record<string, string>;

  constructor(
    readonly token: string,
    private readonly fetchFn: Fetch = defaultFetch,
  ) {
    this.headers = { Authorization: `Bearer ${token}` };
  }

  private get<P extends PathWith<"get">>(
    path: P,
    params: PathParams<P, "get">,
  ): Promise<Answer<P, "get">> {
    return json(this.fetchFn, fill(path, params), { headers: this.headers });
  }

  private post<P extends PathWith<"post">>(
    path: P,
    params: PathParams<P, "post">,
    ...body: BodyArgs<P, "post">
  ): Promise<Answer<P, "post">> {
    return json(this.fetchFn, fill(path, params), {
      method: "POST",
      body: body[0],
      headers: this.headers,
    });
  }

  private put<P extends PathWith<"put">>(
    path: P,
    params: PathParams<P, "put">,
    ...body: BodyArgs<P, "put">
  ): Promise<Answer<P, "put">> {
    return json(this.fetchFn, fill(path, params), {
      method: "PUT",
      body: body[0],
      headers: this.headers,
    });
  }

  studies(): Promise<StudyPublic[]> {
    return this.get("/api/v1/studies", {});
  }

  study(id: string): Promise<StudyDetail> {
    return this.get("/api/v1/studies/{study_id}", { study_id: id });
  }

  createStudy(body: StudyCreate): Promise<StudyPublic> {
    return this.post("/api/v1/studies", {}, body);
  }

  /** Check a protocol as creating a study would, without creating it. */
  validateProtocol(body: ProtocolIn): Promise<ProtocolValidation> {
    return this.post("/api/v1/protocols/validate", {}, body);
  }

  /** Archive a study (read-only, listed apart) or bring it back. */
  archive(studyId: string, archived: boolean): Promise<StudyPublic> {
    return this.put("/api/v1/studies/{study_id}/archive", { study_id: studyId }, { archived });
  }

  /** A participant link for the researcher to try the study with (never counted). */
  preview(studyId: string): Promise<ParticipantPublic> {
    return this.post("/api/v1/studies/{study_id}/preview", { study_id: studyId });
  }

  /** Exclude a participant from analysis with a reason (their data stay), or take it back. */
  setExclusion(
    studyId: string,
    participantId: string,
    excluded: boolean,
    reason: string | null,
  ): Promise<Exclusion> {
    return this.put(
      "/api/v1/studies/{study_id}/participants/{participant_id}/exclusion",
      { study_id: studyId, participant_id: participantId },
      { excluded, reason },
    );
  }

  /** Delete every row of a participant; `confirm_label` repeats their label. */
  withdraw(studyId: string, participantId: string, body: WithdrawIn): Promise<WithdrawalOut> {
    return this.post(
      "/api/v1/studies/{study_id}/participants/{participant_id}/withdraw",
      { study_id: studyId, participant_id: participantId },
      body,
    );
  }

  withdrawals(studyId: string): Promise<WithdrawalOut[]> {
    return this.get("/api/v1/studies/{study_id}/withdrawals", { study_id: studyId });
  }

  addParticipants(studyId: string, body: ParticipantsCreate): Promise<ParticipantPublic[]> {
    return this.post("/api/v1/studies/{study_id}/participants", { study_id: studyId }, body);
  }

  /** Open, pause or close the public study link. */
  setEnrolment(studyId: string, status: EnrolmentStatus): Promise<Enrolment> {
    return this.put("/api/v1/studies/{study_id}/enrolment", { study_id: studyId }, { status });
  }

  protocols(): Promise<ProtocolFile[]> {
    return this.get("/api/v1/protocols", {});
  }

  domains(): Promise<DomainPublic[]> {
    return this.get("/api/v1/domains", {});
  }

  /** The live plots' numbers; `options` chooses whose data (default: everyone but excluded). */
  summary(studyId: string, options: SummaryOptions = {}): Promise<StudySummary> {
    const path = fill("/api/v1/studies/{study_id}/summary" satisfies PathWith<"get">, {
      study_id: studyId,
    });
    return json(this.fetchFn, path + analysisQuery(options), { headers: this.headers });
  }

  timeline(studyId: string, participantId: string): Promise<Timeline> {
    return this.get("/api/v1/studies/{study_id}/participants/{participant_id}/timeline", {
      study_id: studyId,
      participant_id: participantId,
    });
  }

  exportPath(studyId: string, table: ExportTable | "zip"): string {
    return table === "zip"
      ? fill("/api/v1/studies/{study_id}/export.zip" satisfies PathWith<"get">, {
          study_id: studyId,
        })
      : fill("/api/v1/studies/{study_id}/export/{table}.csv" satisfies PathWith<"get">, {
          study_id: studyId,
          table,
        });
  }

  /** The study's analysis so far (what `preflab analyze` writes to analysis.json). */
  analysis(studyId: string, options: AnalysisOptions = {}): Promise<StudyAnalysis> {
    const path = fill("/api/v1/studies/{study_id}/analysis" satisfies PathWith<"get">, {
      study_id: studyId,
    });
    return json(this.fetchFn, path + analysisQuery(options), { headers: this.headers });
  }

  /** The analysis report (analysis.json, report.md, report.html, figures) as a zip. */
  async downloadAnalysis(studyId: string, options: AnalysisOptions = {}): Promise<Blob> {
    const path = fill("/api/v1/studies/{study_id}/analysis.zip" satisfies PathWith<"get">, {
      study_id: studyId,
    });
    const response = await request(this.fetchFn, path + analysisQuery(options), {
      headers: { ...this.headers, Accept: "*/*" },
    });
    return response.blob();
  }

  /** Fetch an export with the bearer token (a plain link cannot carry it). */
  async download(studyId: string, table: ExportTable | "zip"): Promise<Blob> {
    const response = await request(this.fetchFn, this.exportPath(studyId, table), {
      headers: { ...this.headers, Accept: "*/*" },
    });
    return response.blob();
  }
}
