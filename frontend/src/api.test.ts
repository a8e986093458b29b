import { describe, expect, expectTypeOf, it } from "vitest";
import {
  type Answer,
  ApiError,
  type BodyArgs,
  NetworkError,
  ParticipantApi,
  type PathParams,
  type PathWith,
  type PlayOut,
  type RankingIn,
  ResearcherApi,
  type SessionDocument,
  type StudyDetail,
  isRetryable,
  parseProblems,
} from "./api";

interface Call {
  url: string;
  init: RequestInit | undefined;
}

function recorder(respond: (call: Call) => Response | Promise<Response>) {
  const calls: Call[] = [];
  const fetchFn = async (url: string, init?: RequestInit) => {
    const call = { url, init };
    calls.push(call);
    return respond(call);
  };
  return { calls, fetchFn };
}

const json = (body: unknown, status = 200) =>
  new Response(JSON.stringify(body), { status, headers: { "Content-Type": "application/json" } });

describe("ParticipantApi", () => {
  it("sends the token header and the ranking body with wire names as they are", async () => {
    const { calls, fetchFn } = recorder(() => json({ step: "ranking" }));
    const api = new ParticipantApi("tok-1", fetchFn);
    await api.submitRanking({
      query_id: "q1",
      ranking: ["c2", "c1", "c3"],
      client_event_id: "e-1",
      plays: { c1: 1, c2: 0, c3: 2 },
      elapsed_ms: 1234,
    });
    const call = calls[0] as Call;
    expect(call.url).toBe("/api/v1/session/rankings");
    expect(call.init?.method).toBe("POST");
    expect((call.init?.headers as Record<string, string>)["X-Participant-Token"]).toBe("tok-1");
    expect(JSON.parse(String(call.init?.body))).toEqual({
      query_id: "q1",
      ranking: ["c2", "c1", "c3"],
      client_event_id: "e-1",
      plays: { c1: 1, c2: 0, c3: 2 },
      elapsed_ms: 1234,
    });
  });

  it("sends held plays and viewing records as one batch that outlives the page", async () => {
    const { calls, fetchFn } = recorder(() => json({ plays: [], views: [] }, 201));
    const api = new ParticipantApi("t", fetchFn);
    const view = {
      client_event_id: "v1",
      clip_kind: "candidate" as const,
      candidate_id: "c1",
      kind: "ended" as const,
      position_s: 5,
      watched_fraction: 1,
    };
    const play = { client_event_id: "p1", candidate_id: "c1", kind: "candidate" as const };
    await api.logEvents([{ play }, { view }, { play: { ...play, client_event_id: "p2" } }]);
    const [call] = calls;
    expect(call?.url).toBe("/api/v1/session/events");
    expect(call?.init?.keepalive).toBe(true);
    expect(JSON.parse(String(call?.init?.body))).toEqual({
      plays: [play, { ...play, client_event_id: "p2" }],
      views: [view],
    });
  });

  it("uses the fixed paths of API v1", async () => {
    const { calls, fetchFn } = recorder(() => json({}));
    const api = new ParticipantApi("t", fetchFn);
    await api.session();
    await api.consent(true);
    await api.instructionsDone();
    await api.logEvents([
      { play: { client_event_id: "p1", candidate_id: "c1", kind: "candidate" } },
    ]);
    await api.setFavorite("c2");
    await api.predictedBest();
    await api.finishTrial();
    await api.submitQuestionnaire({ ba1: 4 });
    await api.submitBlockRanking(["t2", "t1"]);
    expect(calls.map((c) => `${c.init?.method} ${c.url}`)).toEqual([
      "GET /api/v1/session",
      "POST /api/v1/session/consent",
      "POST /api/v1/session/instructions/done",
      "POST /api/v1/session/events",
      "POST /api/v1/session/favorite",
      "GET /api/v1/session/predicted-best",
      "POST /api/v1/session/finish-trial",
      "POST /api/v1/session/questionnaire",
      "POST /api/v1/session/block-ranking",
    ]);
    expect(JSON.parse(String(calls[1]?.init?.body))).toEqual({ agree: true });
    expect(JSON.parse(String(calls[4]?.init?.body))).toEqual({ candidate_id: "c2" });
    expect(JSON.parse(String(calls[7]?.init?.body))).toEqual({ answers: { ba1: 4 } });
    expect(JSON.parse(String(calls[8]?.init?.body))).toEqual({ ranking: ["t2", "t1"] });
  });

  it("turns error statuses into ApiError with the server's message and body", async () => {
    const conflictBody = {
      detail: "stale query",
      code: "stale_query",
      session: { step: "ranking" },
    };
    const { fetchFn } = recorder(() => json(conflictBody, 409));
    const error = await new ParticipantApi("t", fetchFn).session().catch((e: unknown) => e);
    expect(error).toBeInstanceOf(ApiError);
    expect(error).toMatchObject({ status: 409, message: "stale query", body: conflictBody });
    expect(isRetryable(error)).toBe(false);
  });

  it("turns a failed fetch into a retryable NetworkError", async () => {
    const { fetchFn } = recorder(() => {
      throw new TypeError("Failed to fetch");
    });
    const error = await new ParticipantApi("t", fetchFn).session().catch((e: unknown) => e);
    expect(error).toBeInstanceOf(NetworkError);
    expect(isRetryable(error)).toBe(true);
    expect(isRetryable(new ApiError(502, "", [], null))).toBe(true);
    expect(isRetryable(new ApiError(500, "", [], null))).toBe(false);
  });

  it("falls back to the HTTP status when the error body is not JSON", async () => {
    const { fetchFn } = recorder(() => new Response("<html>gateway</html>", { status: 500 }));
    const error = (await new ParticipantApi("t", fetchFn)
      .consent(true)
      .catch((e: unknown) => e)) as ApiError;
    expect(error.message).toBe("<html>gateway</html>");
    expect(error.status).toBe(500);
  });
});

describe("ResearcherApi", () => {
  it("opens, pauses and closes enrolment with PUT", async () => {
    const answer = { status: "paused", accepting: false, reason: "enrolment is paused" };
    const { calls, fetchFn } = recorder(() => json(answer));
    const api = new ResearcherApi("rt", fetchFn);
    expect(await api.setEnrolment("7", "paused")).toEqual(answer);
    const call = calls[0] as Call;
    expect(call.url).toBe("/api/v1/studies/7/enrolment");
    expect(call.init?.method).toBe("PUT");
    expect(JSON.parse(String(call.init?.body))).toEqual({ status: "paused" });
  });

  it("sends the bearer token and builds export paths", async () => {
    const { calls, fetchFn } = recorder(() => new Response("a,b\n1,2\n", { status: 200 }));
    const api = new ResearcherApi("secret", fetchFn);
    const blob = await api.download("7", "rankings");
    expect(await blob.text()).toBe("a,b\n1,2\n");
    expect(calls[0]?.url).toBe("/api/v1/studies/7/export/rankings.csv");
    expect((calls[0]?.init?.headers as Record<string, string>).Authorization).toBe("Bearer secret");
    expect(api.exportPath("7", "zip")).toBe("/api/v1/studies/7/export.zip");
  });

  it("posts participants and studies with their wire fields", async () => {
    const { calls, fetchFn } = recorder(() => json([]));
    const api = new ResearcherApi("s", fetchFn);
    await api.addParticipants("3", { count: 2, labels: ["P1", "P2"] });
    await api.createStudy({ protocol: "quick-pilot.yaml", name: "Pilot" });
    expect(calls[0]?.url).toBe("/api/v1/studies/3/participants");
    expect(JSON.parse(String(calls[0]?.init?.body))).toEqual({ count: 2, labels: ["P1", "P2"] });
    expect(JSON.parse(String(calls[1]?.init?.body))).toEqual({
      protocol: "quick-pilot.yaml",
      name: "Pilot",
    });
  });
});

describe("the operation types", () => {
  // Checked by the type checker (npm run typecheck, npm run build); at run time
  // these assertions do nothing.
  it("take answers, bodies and path parameters from the OpenAPI document", () => {
    expectTypeOf<Answer<"/api/v1/session", "get">>().toEqualTypeOf<SessionDocument>();
    expectTypeOf<Answer<"/api/v1/session/plays", "post">>().toEqualTypeOf<PlayOut>(); // a 201
    expectTypeOf<Answer<"/api/v1/studies/{study_id}", "get">>().toEqualTypeOf<StudyDetail>();
    expectTypeOf<BodyArgs<"/api/v1/session/rankings", "post">>().toEqualTypeOf<[body: RankingIn]>();
    expectTypeOf<BodyArgs<"/api/v1/session/finish-trial", "post">>().toEqualTypeOf<[]>();
    expectTypeOf<PathParams<"/api/v1/studies/{study_id}/summary", "get">>().toEqualTypeOf<{
      study_id: string | number;
    }>();
    expectTypeOf<"/api/v1/session/rankings">().not.toExtend<PathWith<"get">>();
  });
});

describe("parseProblems", () => {
  it("reads the server's protocol problems with their field paths", () => {
    const parsed = parseProblems({
      detail: "quick.yaml: 1 problem",
      problems: [{ path: "blocks.0.algorithms", message: "each algorithm may appear once" }],
    });
    expect(parsed.message).toBe("quick.yaml: 1 problem");
    expect(parsed.problems).toEqual([
      { path: "blocks.0.algorithms", message: "each algorithm may appear once" },
    ]);
  });

  it("reads FastAPI's validation errors, dropping the 'body' prefix", () => {
    const parsed = parseProblems({
      detail: [{ loc: ["body", "ranking", 0], msg: "not a string" }],
    });
    expect(parsed.problems).toEqual([{ path: "ranking.0", message: "not a string" }]);
    expect(parsed.message).toBe("ranking.0: not a string");
  });

  it("copes with bodies that are not objects", () => {
    expect(parseProblems(null)).toEqual({ message: "", problems: [] });
    expect(parseProblems("plain text")).toEqual({ message: "plain text", problems: [] });
  });
});
