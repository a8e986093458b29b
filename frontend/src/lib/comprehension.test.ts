import { describe, expect, it } from "vitest";
import { questionNumbers, restoreChoices } from "./comprehension";

const questions = [
  { id: "q1", text: "Left is?", options: ["best", "worst"] },
  { id: "q2", text: "Favorite?", options: ["kept", "ranked"] },
  { id: "q3", text: "Finish?", options: ["after 2", "any time"] },
];

describe("comprehension answers", () => {
  it("clears the answers found wrong since the draft was saved, keeps the rest", () => {
    const c = { questions, attempt: 2, wrong: ["q1", "q3"] };
    const saved = { attempt: 1, answers: { q1: "best", q2: "kept", q3: "any time" } };
    expect(restoreChoices(c, saved)).toEqual({ q2: "kept" });
  });

  it("keeps answers given for the current attempt", () => {
    const c = { questions, attempt: 2, wrong: ["q1"] };
    expect(restoreChoices(c, { attempt: 2, answers: { q1: "worst" } })).toEqual({ q1: "worst" });
  });

  it("drops options that do not exist and reads junk as nothing", () => {
    const c = { questions, attempt: 1, wrong: [] };
    expect(restoreChoices(c, { attempt: 1, answers: { q1: "maybe", q9: "x" } })).toEqual({});
    expect(restoreChoices(c, "junk")).toEqual({});
    expect(restoreChoices(c, { answers: 3 })).toEqual({});
  });

  it("names questions by number", () => {
    expect(questionNumbers({ questions }, ["q2"])).toBe("question 2");
    expect(questionNumbers({ questions }, ["q3", "q1"])).toBe("questions 1 and 3");
  });
});
