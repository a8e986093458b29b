import { describe, expect, it } from "vitest";
import {
  type KeyValueStore,
  draftKey,
  loadAnswers,
  loadDraft,
  prune,
  saveAnswers,
  saveDraft,
  uuid4,
} from "./draft";

class MemoryStore implements KeyValueStore {
  map = new Map<string, string>();
  getItem(k: string) {
    return this.map.get(k) ?? null;
  }
  setItem(k: string, v: string) {
    this.map.set(k, v);
  }
  removeItem(k: string) {
    this.map.delete(k);
  }
  get length() {
    return this.map.size;
  }
  key(i: number) {
    return [...this.map.keys()][i] ?? null;
  }
}

const draft = {
  slots: ["c1", null, "c2"],
  plays: { c1: 2, c2: 0, c3: 1 },
  elapsed_ms: 4200,
  pending_submit: {
    client_event_id: "e-1",
    ranking: ["c2", "c3", "c1"],
    plays: { c1: 2 },
    elapsed_ms: 4100,
  },
};

describe("drafts", () => {
  it("round-trips a draft, including a pending submit", () => {
    const store = new MemoryStore();
    saveDraft(store, "tok", "query:q1", draft);
    expect(loadDraft(store, "tok", "query:q1")).toEqual(draft);
  });

  it("keeps what was watched, so a reload does not ask to watch the clips again", () => {
    const store = new MemoryStore();
    const viewing = { watched: { "candidate:c1": [[0, 5]] as [number, number][] }, ended: ["c1"] };
    saveDraft(store, "tok", "query:q1", { ...draft, viewing });
    expect(loadDraft(store, "tok", "query:q1")?.viewing).toEqual(viewing);
  });

  it("keeps a pending submit's timing, so a resend after a reload carries the same moments", () => {
    const store = new MemoryStore();
    const timing = {
      query_shown_ms: 120.5,
      clips_ready_ms: null,
      first_play_ms: 900,
      submitted_ms: 4220.25,
    };
    saveDraft(store, "tok", "q", { ...draft, pending_submit: { ...draft.pending_submit, timing } });
    expect(loadDraft(store, "tok", "q")?.pending_submit?.timing).toEqual(timing);
    // A malformed timing is left out; the ranking itself still goes.
    const bad = { ...timing, submitted_ms: -1 };
    saveDraft(store, "tok", "q", {
      ...draft,
      pending_submit: { ...draft.pending_submit, timing: bad },
    });
    const loaded = loadDraft(store, "tok", "q")?.pending_submit;
    expect(loaded?.ranking).toEqual(draft.pending_submit.ranking);
    expect(loaded?.timing).toBeUndefined();
  });

  it("keeps drafts apart per participant and per screen", () => {
    const store = new MemoryStore();
    saveDraft(store, "tok", "query:q1", draft);
    expect(loadDraft(store, "other", "query:q1")).toBeNull();
    expect(loadDraft(store, "tok", "query:q2")).toBeNull();
  });

  it("reads malformed drafts as none instead of trusting them", () => {
    const store = new MemoryStore();
    const key = draftKey("tok", "query:q1");
    for (const bad of [
      "{",
      "42",
      JSON.stringify({ slots: [1], plays: {}, elapsed_ms: 0 }),
      JSON.stringify({ slots: [], plays: { a: -1 }, elapsed_ms: 0 }),
    ]) {
      store.setItem(key, bad);
      expect(loadDraft(store, "tok", "query:q1")).toBeNull();
    }
  });

  it("drops a malformed pending submit but keeps the arrangement", () => {
    const store = new MemoryStore();
    store.setItem(
      draftKey("tok", "s"),
      JSON.stringify({ ...draft, pending_submit: { client_event_id: 5 } }),
    );
    const loaded = loadDraft(store, "tok", "s");
    expect(loaded?.slots).toEqual(draft.slots);
    expect(loaded?.pending_submit).toBeNull();
  });

  it("prunes every other draft of the participant, and only theirs", () => {
    const store = new MemoryStore();
    saveDraft(store, "tok", "query:q1", draft);
    saveDraft(store, "tok", "query:q2", draft);
    saveDraft(store, "other", "query:q1", draft);
    store.setItem("unrelated", "x");
    prune(store, "tok", "query:q2");
    expect(loadDraft(store, "tok", "query:q1")).toBeNull();
    expect(loadDraft(store, "tok", "query:q2")).not.toBeNull();
    expect(loadDraft(store, "other", "query:q1")).not.toBeNull();
    expect(store.getItem("unrelated")).toBe("x");
  });

  it("survives storage that throws (private browsing)", () => {
    const broken: KeyValueStore = {
      getItem() {
        throw new Error("denied");
      },
      setItem() {
        throw new Error("denied");
      },
      removeItem() {
        throw new Error("denied");
      },
      length: 0,
      key() {
        throw new Error("denied");
      },
    };
    expect(() => saveDraft(broken, "t", "s", draft)).not.toThrow();
    expect(loadDraft(broken, "t", "s")).toBeNull();
    expect(() => prune(broken, "t", null)).not.toThrow();
  });

  it("round-trips form answers", () => {
    const store = new MemoryStore();
    saveAnswers(store, "tok", "questionnaire:t1", { ba1: 3 });
    expect(loadAnswers(store, "tok", "questionnaire:t1")).toEqual({ ba1: 3 });
  });
});

describe("uuid4", () => {
  it("makes RFC 4122 version-4 ids", () => {
    const id = uuid4();
    expect(id).toMatch(/^[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}$/);
    expect(uuid4()).not.toBe(id);
  });

  it("sets the version and variant bits whatever the random bytes", () => {
    expect(uuid4((b) => b.fill(0xff))).toBe("ffffffff-ffff-4fff-bfff-ffffffffffff");
    expect(uuid4((b) => b.fill(0))).toBe("00000000-0000-4000-8000-000000000000");
  });
});
