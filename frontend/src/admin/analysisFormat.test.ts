import { describe, expect, it } from "vitest";
import type { StudyAnalysis } from "../api";
import {
  exclusionCounts,
  formatInterval,
  formatNumber,
  formatP,
  measureName,
} from "./analysisFormat";

describe("analysis formatting", () => {
  it("writes p as the paper does", () => {
    expect(formatP(0.0321)).toBe(".032");
    expect(formatP(0.0004)).toBe("< .001");
    expect(formatP(1)).toBe("1.000");
    expect(formatP(null)).toBe("–");
  });

  it("writes numbers, intervals and measure names", () => {
    expect(formatNumber(0.4139)).toBe("0.41");
    expect(formatNumber(5.5, 1)).toBe("5.5");
    expect(formatNumber(undefined)).toBe("–");
    expect(formatInterval([0.912, 0.951])).toBe("[0.91, 0.95]");
    expect(formatInterval(null)).toBe("–");
    expect(measureName("block_rank")).toBe("block rank");
    expect(measureName("BA")).toBe("BA");
  });

  it("counts exclusion reasons without their details", () => {
    const analysis = {
      n: {
        excluded: [
          { participant_id: 1, label: "a", reasons: ["incomplete (at step ranking)"] },
          { participant_id: 2, label: "b", reasons: ["incomplete (at step consent)"] },
          {
            participant_id: 3,
            label: "c",
            reasons: ["simulated participant", "excluded by the researcher: asleep"],
          },
        ],
      },
    } as unknown as StudyAnalysis;
    expect(exclusionCounts(analysis)).toEqual([
      ["incomplete", 2],
      ["excluded by the researcher", 1],
      ["simulated participant", 1],
    ]);
  });
});
