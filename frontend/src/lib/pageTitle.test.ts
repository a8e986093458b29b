import { describe, expect, it } from "vitest";
import { pageTitle } from "./pageTitle";

const study = { title: "Handover study" };

describe("page title", () => {
  it("names the screen and the study", () => {
    expect(pageTitle({ step: "consent", study })).toBe("Consent · Handover study");
    expect(pageTitle({ step: "done", study })).toBe("Done · Handover study");
  });

  it("names the trial while ranking, with the part when there are several", () => {
    const trial = { index: 1, label: "Trial 2" };
    const block = { index: 0, n_blocks: 1, n_trials: 3 };
    expect(pageTitle({ step: "ranking", study, trial, block })).toBe(
      "Trial 2 of 3 · Handover study",
    );
    expect(pageTitle({ step: "ranking", study, trial, block: { ...block, n_blocks: 2 } })).toBe(
      "Part 1 of 2, Trial 2 of 3 · Handover study",
    );
  });

  it("falls back to the study alone, and never shows an empty title", () => {
    expect(pageTitle({ step: "unknown", study })).toBe("Handover study");
    expect(pageTitle({ step: "consent", study: { title: " " } })).toBe("Consent · Study");
  });
});
