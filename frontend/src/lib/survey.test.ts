import { describe, expect, it } from "vitest";
import type { SurveyItemOut } from "../api";
import {
  characterCount,
  cleanSurvey,
  emptySurvey,
  itemProblem,
  numberRule,
  parseNumber,
  surveyBody,
  surveyProblems,
} from "./survey";

function item(over: Partial<SurveyItemOut> & Pick<SurveyItemOut, "id" | "kind">): SurveyItemOut {
  return {
    text: "?",
    options: [],
    min: null,
    max: null,
    integer: true,
    max_length: 500,
    required: true,
    prefer_not_to_say: true,
    ...over,
  };
}

const gender = item({ id: "gender", kind: "single", options: ["Woman", "Man", "Non-binary"] });
const ethnicity = item({
  id: "ethnicity",
  kind: "multiple",
  options: ["Asian", "Black", "White", "Other"],
});
const age = item({ id: "age", kind: "number", min: 18, max: 99 });
const hours = item({ id: "hours", kind: "number", min: 0, integer: false, required: false });
const comments = item({
  id: "comments",
  kind: "text",
  max_length: 10,
  required: false,
  prefer_not_to_say: false,
});
const items = [gender, ethnicity, age, hours, comments];

describe("survey checks", () => {
  it("asks for every required item, and only those", () => {
    const problems = surveyProblems(items, emptySurvey());
    expect([...problems.keys()]).toEqual(["gender", "ethnicity", "age"]);
    expect(problems.get("ethnicity")).toMatch(/at least one/);
  });

  it("takes 'prefer not to say' as an answer", () => {
    const problems = surveyProblems(items, {
      values: {},
      declined: ["gender", "ethnicity", "age"],
    });
    expect(problems.size).toBe(0);
  });

  it("checks numbers against the item's range and integer rule", () => {
    const at = (v: string) => itemProblem(age, { values: { age: v }, declined: [] });
    expect(at("42")).toBeNull();
    expect(at(" 18 ")).toBeNull();
    expect(at("17")).toBe("Please enter a whole number from 18 to 99.");
    expect(at("100")).toMatch(/from 18 to 99/);
    expect(at("42.5")).toMatch(/whole number/);
    expect(at("forty")).toMatch(/whole number/);
    expect(at("4e1")).toBeNull();
    const h = (v: string) => itemProblem(hours, { values: { hours: v }, declined: [] });
    expect(h("2,5")).toBeNull();
    expect(h("-1")).toBe("Please enter a number of at least 0.");
    expect(h("")).toBeNull(); // optional
  });

  it("counts characters as the server does, with emoji as one", () => {
    expect(characterCount("héllo")).toBe(5);
    expect(characterCount("👍👍")).toBe(2);
    const t = (v: string) => itemProblem(comments, { values: { comments: v }, declined: [] });
    expect(t("👍".repeat(10))).toBeNull();
    expect(t("x".repeat(11))).toBe(
      "This answer has 11 characters; please shorten it to 10 at most.",
    );
    expect(t("a\u0007b")).toMatch(/cannot be stored/);
    expect(t("a\nb\tc")).toBeNull();
  });

  it("parses typed numbers strictly", () => {
    expect(parseNumber("12")).toBe(12);
    expect(parseNumber("-3.5")).toBe(-3.5);
    expect(parseNumber("3,5")).toBe(3.5);
    expect(parseNumber(".5")).toBe(0.5);
    expect(parseNumber("")).toBeNull();
    expect(parseNumber("12abc")).toBeNull();
    expect(parseNumber("1e999")).toBeNull();
    expect(parseNumber("0x10")).toBeNull();
  });

  it("phrases the accepted range", () => {
    expect(numberRule(age)).toBe("a whole number from 18 to 99");
    expect(numberRule(hours)).toBe("a number of at least 0");
    expect(numberRule({ min: null, max: 5, integer: true })).toBe("a whole number of at most 5");
    expect(numberRule({ min: null, max: null, integer: false })).toBe("a number");
  });
});

describe("survey body", () => {
  it("sends answers in the server's types and the declined items apart", () => {
    const body = surveyBody(items, {
      values: {
        gender: "Woman",
        ethnicity: ["White", "Asian"],
        age: "34",
        hours: "",
        comments: "fine",
      },
      declined: [],
    });
    expect(body).toEqual({
      // Options in the order listed, numbers as numbers, unanswered optional items left out.
      answers: { gender: "Woman", ethnicity: ["Asian", "White"], age: 34, comments: "fine" },
      prefer_not_to_say: [],
    });
  });

  it("does not send the answer of an item declined afterwards", () => {
    const body = surveyBody(items, {
      values: { gender: "Man", age: "40", ethnicity: ["Black"] },
      declined: ["gender"],
    });
    expect(body.answers).toEqual({ age: 40, ethnicity: ["Black"] });
    expect(body.prefer_not_to_say).toEqual(["gender"]);
  });
});

describe("survey drafts", () => {
  it("keeps what still fits the survey", () => {
    const raw = JSON.parse(
      JSON.stringify({
        values: {
          gender: "Woman",
          ethnicity: ["White", "Martian", "White"],
          age: "3",
          gone: "x",
          comments: 5,
        },
        declined: ["age", "comments", "gone", 7],
      }),
    );
    expect(cleanSurvey(items, raw)).toEqual({
      values: { gender: "Woman", ethnicity: ["White"], age: "3" },
      // comments does not offer "prefer not to say"; gone is no item of this survey.
      declined: ["age"],
    });
  });

  it("drops an option that is no longer offered and reads junk as empty", () => {
    expect(cleanSurvey(items, { values: { gender: "Other" } }).values).toEqual({});
    expect(cleanSurvey(items, null)).toEqual(emptySurvey());
    expect(cleanSurvey(items, "junk")).toEqual(emptySurvey());
  });
});
