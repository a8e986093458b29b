import { describe, expect, it } from "vitest";
import {
  absoluteUrl,
  formatAgo,
  formatConditionKey,
  formatConditionOrder,
  formatOutcome,
  formatProgress,
  formatSource,
} from "./format";

describe("dashboard formatting", () => {
  it("describes progress by block, trial, query and step (1-based for people)", () => {
    expect(formatProgress({ block_index: 0, trial_index: 1, iteration: 2, step: "ranking" })).toBe(
      "block 1 · trial 2 · query 3 — ranking",
    );
    expect(
      formatProgress({ block_index: 1, trial_index: 2, iteration: 5, step: "questionnaire" }),
    ).toBe("block 2 · trial 3 — questionnaire");
    expect(
      formatProgress({ block_index: null, trial_index: null, iteration: null, step: "consent" }),
    ).toBe("consent");
    expect(formatProgress(null)).toBe("–");
  });

  it("lists the condition order one block per line", () => {
    const order = {
      blocks: [
        {
          block: "social",
          trials: [
            { algorithm: "cmaes", variant: "sad" },
            { algorithm: "cmaes-ig", variant: "happy" },
          ],
        },
        { block: "physical", trials: [{ algorithm: "infogain", variant: "cup" }] },
      ],
    };
    expect(formatConditionOrder(order)).toEqual([
      "social: cmaes × sad, cmaes-ig × happy",
      "physical: infogain × cup",
    ]);
    expect(formatConditionOrder({ unexpected: 1 })).toEqual(['{"unexpected":1}']);
  });

  it("says how long ago", () => {
    const now = new Date("2025-01-01T12:00:00Z");
    expect(formatAgo("2025-01-01T11:59:50Z", now)).toBe("just now");
    expect(formatAgo("2025-01-01T11:50:00Z", now)).toBe("10 min ago");
    expect(formatAgo("2025-01-01T09:00:00Z", now)).toBe("3 h ago");
    expect(formatAgo(null, now)).toBe("never");
  });

  it("makes participant links absolute", () => {
    expect(absoluteUrl("/p/tok", "http://lab:8000")).toBe("http://lab:8000/p/tok");
    expect(absoluteUrl("http://x/p/tok", "http://lab:8000")).toBe("http://x/p/tok");
  });

  it("reads a condition key one block per line, and shows an unknown one as it is", () => {
    expect(
      formatConditionKey("physical[cmaes-ig:marker,cmaes:cup]|social[infogain:happy]"),
    ).toEqual(["physical: cmaes-ig × marker, cmaes × cup", "social: infogain × happy"]);
    expect(formatConditionKey("random")).toEqual(["random"]);
  });

  it("names sources and outcomes for people", () => {
    expect(formatSource("join")).toBe("public link");
    expect(formatOutcome("screened_out")).toBe("screened out");
    expect(formatOutcome(null)).toBe("under way");
  });
});
