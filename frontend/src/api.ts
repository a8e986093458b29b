/**
 * The typed client of the study server: the participant API v1 and the
 * researcher API. This is the one place that knows paths, headers and wire
 * field names; the names stay snake_case end to end (the same as in Python
 * and in the OpenAPI document), so nothing is renamed here either.
 */

// ---------------------------------------------------------------- participant

export type Step =
  "consent" | "instructions" | "ranking" | "questionnaire" | "block_ranking" | "done";

export const STEPS: readonly Step[] = [
  "consent",
  "instructions",
  "ranking",
  "questionnaire",
  "block_ranking",
  "done",
];

export interface BlockInfo {
  index: number;
  name: string;
  title: string;
  description: string;
  n_blocks: number;
  n_trials: number;
}

export interface TrialInfo {
  id: string;
  index: number;
  /** "Trial 1", "Trial 2", ... (never the algorithm). */
  label: string;
  variant: string;
  /** What to rank for (the variant's prompt in the protocol); may be empty. */
  prompt: string;
  domain: string;
  /** Rankings already submitted in this trial (0 while the first query is pending). */
  iteration: number;
  min_iterations: number;
  max_iterations: number;
  can_finish: boolean;
}

export interface Candidate {
  id: string;
  trajectory_id: number;
  clip_url: string | null;
}

export interface Query {
  id: string;
  candidates: Candidate[];
}

/** An item shown outside a query: the predicted best. */
export interface ClipRef {
  trajectory_id: number;
  clip_url: string | null;
}

/** The favorite: a copy of a candidate, kept across the trial's queries. */
export interface Favorite extends ClipRef {
  candidate_id: string | null;
}

export interface LikertItem {
  id: string;
  text: string;
  construct: string;
}

export interface ScaleLabel {
  value: number;
  label: string;
}

export interface LikertScale {
  min: number;
  max: number;
  /** Anchor labels (usually the two ends, sometimes every point). */
  labels: ScaleLabel[];
}

export interface QuestionnaireInfo {
  trial_id: string;
  title: string;
  prompt: string;
  items: LikertItem[];
  scale: LikertScale;
}

export interface BlockRankingTrial {
  id: string;
  label: string;
}

export interface BlockRankingInfo {
  title: string;
  prompt: string;
  trials: BlockRankingTrial[];
}

export interface CompletionInfo {
  status: "completed" | "declined";
  message: string;
  code: string | null;
  redirect_url: string | null;
}

/** A text page of the protocol (consent form, instructions). */
export interface PageInfo {
  title: string;
  text: string;
  button_label: string;
}

export interface ConsentInfo extends PageInfo {
  decline_label: string;
}

export interface SessionDoc {
  step: Step;
  study: { title: string } | null;
  consent: ConsentInfo | null;
  instructions: PageInfo | null;
  block: BlockInfo | null;
  trial: TrialInfo | null;
  query: Query | null;
  favorite: Favorite | null;
  questionnaire: QuestionnaireInfo | null;
  block_ranking: BlockRankingInfo | null;
  completion: CompletionInfo | null;
  progress: { trials_completed: number; n_trials: number } | null;
}

export interface RankingSubmit {
  query_id: string;
  ranking: string[];
  client_event_id: string;
  plays: Record<string, number>;
  elapsed_ms: number;
}

export type PlayKind = "candidate" | "favorite" | "predicted_best";

/** What the browser reports and the server cannot see (stored and exported as client_events). */
export interface ClientEvent {
  client_event_id: string;
  kind: "clip_error";
  message: string;
  clip_url?: string;
}

export type PlayEvent =
  | { candidate_id: string; kind: "candidate" | "favorite" }
  | { trajectory_id: number; kind: PlayKind };

// ------------------------------------------------------------------ researcher

/** A participant as the researcher sees it, with where they are now. */
export interface ParticipantPublic {
  id: number;
  label: string;
  token: string;
  url: string;
  condition_index: number | null;
  condition_key: string;
  condition_order: unknown;
  created_at: string | null;
  // Progress (present in study and participant listings):
  step?: Step;
  block_index?: number | null;
  block_name?: string | null;
  trial_id?: string | null;
  trial_index?: number | null;
  algorithm?: string | null;
  variant?: string | null;
  iteration?: number | null;
  trials_completed?: number;
  n_trials?: number;
  consented_at?: string | null;
  completed_at?: string | null;
  last_seen_at?: string | null;
}

export interface StudyBlock {
  name: string;
  title: string;
  domain: string;
  algorithms: string[];
  variants: string[];
}

export interface StudyPublic {
  id: number;
  name: string;
  title: string;
  description: string;
  protocol_name: string;
  protocol_source: string;
  seed: number;
  created_at: string | null;
  counterbalancing: string;
  blocks: StudyBlock[];
  /** domain name -> fingerprint of its features at creation */
  domains: Record<string, string>;
  n_participants: number;
  participants_by_step: Record<string, number>;
  /** Only in `GET /api/v1/studies/{id}`. */
  participants?: ParticipantPublic[];
  conditions?: Array<{ index: number | null; key: string; participants: number }>;
}

export interface ProtocolFile {
  /** File name in study_protocols/, what `POST /api/v1/studies` takes as `protocol`. */
  file: string;
  name: string | null;
  title: string | null;
  description: string | null;
  /** Why the file cannot be used as it is (validation error), else null. */
  error: string | null;
}

export interface DomainPublic {
  name: string;
  dim: number;
  n_items: number;
  variants: string[];
  synthetic: boolean;
  has_clips: boolean;
  description: string;
  source: string;
  fingerprint: string;
  inspector_url?: string | null;
}

export interface MeanSe {
  /** null when no participant contributes yet */
  mean: number | null;
  /** standard error over participants; null for n < 2 */
  se: number | null;
  n: number;
}

export interface RewardPoint extends MeanSe {
  iteration: number;
}

export interface ConstructScore extends MeanSe {
  construct: string;
}

export interface AlgorithmSummary {
  algorithm: string;
  n_trials_started: number;
  n_trials_finished: number;
  /** mean estimated reward of the shown items, by iteration (0-based) */
  reward_by_iteration: RewardPoint[];
  likert: ConstructScore[];
  /** end-of-block rank, 0 = lowest */
  block_rank: MeanSe;
}

export interface StudySummary {
  study_id: number;
  n_participants: number;
  n_completed: number;
  reward_definition: string;
  block_rank_coding: string;
  algorithms: AlgorithmSummary[];
}

export interface TimelineEvent {
  at: string;
  /** created, consent, instructions_done, trial_started, query_shown, ranking, play, favorite,
   * predicted_best, trial_finished, questionnaire, block_ranking, completed */
  kind: string;
  trial_id: string | null;
  trial_label: string | null;
  block_name: string | null;
  algorithm: string | null;
  variant: string | null;
  iteration: number | null;
  data: Record<string, unknown>;
}

export interface Timeline {
  participant_id: number;
  label: string;
  step: string;
  condition_key: string;
  events: TimelineEvent[];
}

export const EXPORT_TABLES = [
  "participants",
  "trials",
  "queries",
  "rankings",
  "plays",
  "favorites",
  "predicted_best",
  "client_events",
  "questionnaire",
  "block_rankings",
] as const;
export type ExportTable = (typeof EXPORT_TABLES)[number];

// ---------------------------------------------------------------------- errors

/** One problem reported by the server, with the path of the field it concerns (may be empty). */
export interface FieldProblem {
  path: string;
  message: string;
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
    return [{ path: pathOf(e.loc ?? e.path ?? e.field), message }];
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
  method?: "GET" | "POST" | "DELETE";
  body?: unknown;
  headers: Record<string, string>;
  signal?: AbortSignal;
}

async function request(fetchFn: Fetch, path: string, options: RequestOptions): Promise<Response> {
  const headers: Record<string, string> = { Accept: "application/json", ...options.headers };
  const init: RequestInit = { method: options.method ?? "GET", headers, cache: "no-store" };
  if (options.body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(options.body);
  }
  if (options.signal) init.signal = options.signal;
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

  private post<T>(path: string, body?: unknown): Promise<T> {
    return json<T>(this.fetchFn, path, { method: "POST", body: body ?? {}, headers: this.headers });
  }

  session(): Promise<SessionDoc> {
    return json<SessionDoc>(this.fetchFn, "/api/v1/session", { headers: this.headers });
  }

  consent(agree: boolean): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/consent", { agree });
  }

  instructionsDone(): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/instructions/done");
  }

  submitRanking(body: RankingSubmit): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/rankings", body);
  }

  logPlay(event: PlayEvent): Promise<unknown> {
    return this.post("/api/v1/session/plays", event);
  }

  logClientEvent(event: ClientEvent): Promise<unknown> {
    return this.post("/api/v1/session/client-events", event);
  }

  setFavorite(candidateId: string | null): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/favorite", { candidate_id: candidateId });
  }

  predictedBest(): Promise<ClipRef> {
    return json<ClipRef>(this.fetchFn, "/api/v1/session/predicted-best", { headers: this.headers });
  }

  finishTrial(): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/finish-trial");
  }

  submitQuestionnaire(answers: Record<string, number>): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/questionnaire", { answers });
  }

  submitBlockRanking(ranking: string[]): Promise<SessionDoc> {
    return this.post<SessionDoc>("/api/v1/session/block-ranking", { ranking });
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

  private get<T>(path: string): Promise<T> {
    return json<T>(this.fetchFn, path, { headers: this.headers });
  }

  private post<T>(path: string, body: unknown): Promise<T> {
    return json<T>(this.fetchFn, path, { method: "POST", body, headers: this.headers });
  }

  studies(): Promise<StudyPublic[]> {
    return this.get<StudyPublic[]>("/api/v1/studies");
  }

  study(id: string): Promise<StudyPublic> {
    return this.get<StudyPublic>(`/api/v1/studies/${encodeURIComponent(id)}`);
  }

  createStudy(body: { protocol: string; name: string }): Promise<StudyPublic> {
    return this.post<StudyPublic>("/api/v1/studies", body);
  }

  addParticipants(
    studyId: string,
    body: { count: number; labels?: string[] },
  ): Promise<ParticipantPublic[]> {
    return this.post<ParticipantPublic[]>(
      `/api/v1/studies/${encodeURIComponent(studyId)}/participants`,
      body,
    );
  }

  protocols(): Promise<ProtocolFile[]> {
    return this.get<ProtocolFile[]>("/api/v1/protocols");
  }

  domains(): Promise<DomainPublic[]> {
    return this.get<DomainPublic[]>("/api/v1/domains");
  }

  summary(studyId: string): Promise<StudySummary> {
    return this.get<StudySummary>(`/api/v1/studies/${encodeURIComponent(studyId)}/summary`);
  }

  timeline(studyId: string, participantId: string): Promise<Timeline> {
    return this.get<Timeline>(
      `/api/v1/studies/${encodeURIComponent(studyId)}/participants/${encodeURIComponent(participantId)}/timeline`,
    );
  }

  exportPath(studyId: string, table: ExportTable | "zip"): string {
    const base = `/api/v1/studies/${encodeURIComponent(studyId)}/export`;
    return table === "zip" ? `${base}.zip` : `${base}/${table}.csv`;
  }

  /** Fetch an export with the bearer token (a plain link cannot carry it). */
  async download(studyId: string, table: ExportTable | "zip"): Promise<Blob> {
    const response = await request(this.fetchFn, this.exportPath(studyId, table), {
      headers: { ...this.headers, Accept: "*/*" },
    });
    return response.blob();
  }
}
