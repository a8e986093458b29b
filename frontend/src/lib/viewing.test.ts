import { describe, expect, it } from "vitest";
import {
  type Interval,
  addPlayed,
  emptyViewing,
  intervalsOf,
  listLabels,
  markEnded,
  mergeIntervals,
  parseViewing,
  submitHint,
  unwatchedCandidates,
  viewKey,
  watchedFraction,
} from "./viewing";

/** A TimeRanges as a <video> element's `played` gives it. */
function ranges(list: Interval[]) {
  return {
    length: list.length,
    start: (i: number) => (list[i] as Interval)[0],
    end: (i: number) => (list[i] as Interval)[1],
  };
}

describe("watched fraction", () => {
  it("reads a TimeRanges object", () => {
    expect(
      intervalsOf(
        ranges([
          [0, 1.5],
          [3, 4],
        ]),
      ),
    ).toEqual([
      [0, 1.5],
      [3, 4],
    ]);
    expect(intervalsOf(ranges([]))).toEqual([]);
  });

  it("is the union of the played intervals over the duration", () => {
    // 0-2 and 1-3 overlap (3 s), 4-5 is apart (1 s): 4 s of a 5 s clip.
    const played: Interval[] = [
      [1, 3],
      [0, 2],
      [4, 5],
    ];
    expect(mergeIntervals(played)).toEqual([
      [0, 3],
      [4, 5],
    ]);
    expect(watchedFraction(played, 5)).toBeCloseTo(0.8);
  });

  it("counts a replayed stretch once", () => {
    const again: Interval[] = [
      [0, 1],
      [0, 1],
      [0, 1],
    ];
    expect(watchedFraction(again, 4)).toBeCloseTo(0.25);
  });

  it("joins intervals that touch", () => {
    expect(
      mergeIntervals([
        [2, 3],
        [0, 2],
      ]),
    ).toEqual([[0, 3]]);
  });

  it("stays within 0..1 and is 0 while the duration is unknown", () => {
    expect(watchedFraction([[0, 7]], 5)).toBe(1);
    expect(watchedFraction([[-1, 1]], 4)).toBeCloseTo(0.25);
    expect(watchedFraction([[0, 2]], null)).toBe(0);
    expect(watchedFraction([[0, 2]], Number.NaN)).toBe(0);
    expect(watchedFraction([[0, 2]], Number.POSITIVE_INFINITY)).toBe(0);
    expect(watchedFraction([], 5)).toBe(0);
  });

  it("accumulates over viewings of the same item, separately per item", () => {
    const a = viewKey("candidate", "c1");
    const fav = viewKey("favorite", 17);
    let state = emptyViewing();
    // The first viewing stops at 2 s; the second (a new element, its own `played`) plays 1-4 s.
    let r = addPlayed(state, a, [[0, 2]], 5);
    expect(r.fraction).toBeCloseTo(0.4);
    r = addPlayed(r.state, a, [[1, 4]], 5);
    expect(r.fraction).toBeCloseTo(0.8);
    state = r.state;
    // The favorite is the same clip, but its viewing is its own record.
    r = addPlayed(state, fav, [[0, 1]], 5);
    expect(r.fraction).toBeCloseTo(0.2);
    expect(r.state.watched[a]).toEqual([[0, 4]]);
  });
});

describe("full-view gating", () => {
  const candidates = [
    { id: "c1", clip_url: "/clips/d/v/1.mp4" },
    { id: "c2", clip_url: "/clips/d/v/2.mp4" },
    { id: "c3", clip_url: "/clips/d/v/3.mp4" },
  ];

  it("waits for an ended of every candidate, in the query's order", () => {
    let state = emptyViewing();
    expect(unwatchedCandidates(candidates, state.ended)).toEqual(["c1", "c2", "c3"]);
    state = markEnded(state, "c2");
    state = markEnded(state, "c2");
    expect(state.ended).toEqual(["c2"]);
    expect(unwatchedCandidates(candidates, state.ended)).toEqual(["c1", "c3"]);
    state = markEnded(markEnded(state, "c3"), "c1");
    expect(unwatchedCandidates(candidates, state.ended)).toEqual([]);
  });

  it("watching most of a clip, the favorite or the predicted best does not count", () => {
    // Only `ended` of the candidate itself marks it: played ranges alone never do.
    let state = addPlayed(emptyViewing(), viewKey("candidate", "c1"), [[0, 4.9]], 5).state;
    state = addPlayed(state, viewKey("favorite", 1), [[0, 5]], 5).state;
    state = addPlayed(state, viewKey("predicted_best", 1), [[0, 5]], 5).state;
    expect(unwatchedCandidates(candidates, state.ended)).toEqual(["c1", "c2", "c3"]);
  });

  it("has nothing to wait for on items without a clip", () => {
    expect(
      unwatchedCandidates(
        [
          { id: "c1", clip_url: null },
          { id: "c2", clip_url: "/clips/d/v/2.mp4" },
        ],
        [],
      ),
    ).toEqual(["c2"]);
  });

  it("names what is missing beside the Submit button", () => {
    const base = { filled: 3, slots: 3, allReady: true, unwatched: [], sending: false };
    expect(submitHint(base)).toBe("Ready to submit.");
    expect(submitHint({ ...base, filled: 1 })).toBe("Fill every rank to submit (1 of 3 filled).");
    expect(submitHint({ ...base, unwatched: ["Candidate B"] })).toBe(
      "Watch 1 more clip to the end to submit (Candidate B).",
    );
    expect(submitHint({ ...base, filled: 2, unwatched: ["Candidate A", "Candidate C"] })).toBe(
      "To submit, fill every rank (2 of 3 filled) and watch 2 more clips to the end " +
        "(Candidate A and Candidate C).",
    );
    expect(submitHint({ ...base, allReady: false })).toBe("Waiting for every clip to load.");
    expect(submitHint({ ...base, sending: true })).toBe("Sending…");
  });

  it("says it for each stimulus kind", () => {
    const base = {
      filled: 3,
      slots: 3,
      allReady: true,
      unwatched: ["Candidate A"],
      sending: false,
    };
    expect(submitHint({ ...base, kind: "audio" })).toBe(
      "Listen to 1 more recording to the end to submit (Candidate A).",
    );
    expect(submitHint({ ...base, kind: "image", unwatched: ["Candidate A", "Candidate B"] })).toBe(
      "View 2 more images to submit (Candidate A and Candidate B).",
    );
    expect(submitHint({ ...base, unwatched: [], allReady: false, kind: "audio" })).toBe(
      "Waiting for every recording to load.",
    );
  });

  it("counts an item by its stimulus, whatever its kind", () => {
    const none = {
      renderer: null,
      parameters: null,
      parameter_names: null,
      renderer_options: null,
    };
    const image = {
      ...none,
      kind: "image" as const,
      url: "/clips/d/v/1.png",
      mime_type: "image/png",
    };
    const live = {
      ...none,
      kind: "live" as const,
      url: null,
      mime_type: null,
      renderer: "pylips-face",
    };
    expect(
      unwatchedCandidates(
        [
          { id: "c1", clip_url: null, stimulus: image },
          { id: "c2", clip_url: null, stimulus: live },
          { id: "c3", clip_url: null, stimulus: null },
        ],
        ["c1"],
      ),
    ).toEqual(["c2"]);
  });

  it("lists labels as a sentence", () => {
    expect(listLabels([])).toBe("");
    expect(listLabels(["A"])).toBe("A");
    expect(listLabels(["A", "B", "C"])).toBe("A, B and C");
    expect(listLabels(["A", "B"], "or")).toBe("A or B");
  });
});

describe("viewing state in a draft", () => {
  it("reads back what was saved", () => {
    const state = markEnded(addPlayed(emptyViewing(), "candidate:c1", [[0, 5]], 5).state, "c1");
    expect(parseViewing(JSON.parse(JSON.stringify(state)))).toEqual(state);
  });

  it("drops what is malformed", () => {
    expect(parseViewing(null)).toEqual(emptyViewing());
    expect(parseViewing("x")).toEqual(emptyViewing());
    expect(
      parseViewing({
        watched: { a: [[0, 1], [2, "x"], [3, 1], "y"], b: "no" },
        ended: ["c1", 3, "c1"],
      }),
    ).toEqual({ watched: { a: [[0, 1]] }, ended: ["c1"] });
  });
});
