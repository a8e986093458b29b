import { describe, expect, it } from "vitest";
import { describeDetail, kindName } from "./ParticipantTimeline";

describe("timeline text", () => {
  it("lists shown items by trajectory id and rankings best first", () => {
    expect(
      describeDetail({
        query_id: "q1",
        candidates: [
          { id: "c1", trajectory_id: 12 },
          { id: "c2", trajectory_id: 7 },
        ],
        ranking: ["c2", "c1"],
        elapsed_ms: 1200,
        note: null,
      }),
    ).toBe("query id: q1; candidates: #12 > #7; ranking: c2 > c1; elapsed ms: 1200");
  });

  it("shows other objects as JSON rather than [object Object]", () => {
    expect(describeDetail({ plays: { c1: 2 } })).toBe('plays: {"c1":2}');
  });

  it("names event kinds for people", () => {
    expect(kindName("predicted_best")).toBe("Predicted best");
    expect(kindName("something_new")).toBe("something new");
  });
});
