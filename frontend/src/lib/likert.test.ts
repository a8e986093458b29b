import { describe, expect, it } from "vitest";
import { anchorLabels, cleanAnswers, scaleValues, unanswered } from "./likert";

const q = {
  items: [
    { id: "ba1", text: "x", construct: "BA", attention_check: false },
    { id: "eou1", text: "y", construct: "EOU", attention_check: false },
  ],
  scale: {
    min: 0,
    max: 8,
    labels: [
      { value: 0, label: "Strongly disagree" },
      { value: 8, label: "Strongly agree" },
    ],
  },
};

describe("Likert scales", () => {
  it("lists the values from min to max", () => {
    expect(scaleValues({ min: 0, max: 8 })).toEqual([0, 1, 2, 3, 4, 5, 6, 7, 8]);
    expect(scaleValues({ min: 1, max: 7 })).toHaveLength(7);
    expect(() => scaleValues({ min: 3, max: 3 })).toThrow(/min < max/);
  });

  it("reads anchor labels as the server sends them, or as a map, a full list, a pair of ends", () => {
    expect([...anchorLabels(q.scale)]).toEqual([
      [0, "Strongly disagree"],
      [8, "Strongly agree"],
    ]);
    expect(anchorLabels({ min: 0, max: 8, labels: { "0": "no", "8": "yes" } }).get(8)).toBe("yes");
    expect(anchorLabels({ min: 1, max: 3, labels: ["low", "mid", "high"] }).get(2)).toBe("mid");
    const ends = anchorLabels({ min: 1, max: 7, labels: ["disagree", "agree"] });
    expect([ends.get(1), ends.get(7), ends.get(4)]).toEqual(["disagree", "agree", undefined]);
    // labels outside the scale are ignored rather than shown on a missing point
    expect(anchorLabels({ min: 1, max: 7, labels: { "9": "?" } }).size).toBe(0);
  });

  it("reports unanswered items in order, counting out-of-range answers as missing", () => {
    expect(unanswered(q, {})).toEqual(["ba1", "eou1"]);
    expect(unanswered(q, { eou1: 0 })).toEqual(["ba1"]);
    expect(unanswered(q, { ba1: 9, eou1: 8 })).toEqual(["ba1"]);
    expect(unanswered(q, { ba1: 4, eou1: 8 })).toEqual([]);
  });

  it("cleans a stale draft down to valid answers for this questionnaire", () => {
    expect(cleanAnswers(q, { ba1: 3, eou1: 12, old: 2 })).toEqual({ ba1: 3 });
    expect(cleanAnswers(q, "garbage")).toEqual({});
  });
});
