import { describe, expect, it } from "vitest";
import { ApiError } from "../api";
import { describeError, reportSubmitError, sessionFromConflict } from "./context";

describe("conflict handling", () => {
  const doc = { step: "questionnaire" };
  it("takes the current session document from a 409, bare or nested", () => {
    expect(sessionFromConflict(new ApiError(409, "", [], doc))).toBe(doc);
    expect(sessionFromConflict(new ApiError(409, "", [], { detail: "stale", session: doc }))).toBe(
      doc,
    );
  });

  it("ignores other statuses and bodies without a document", () => {
    expect(sessionFromConflict(new ApiError(422, "", [], doc))).toBeNull();
    expect(sessionFromConflict(new ApiError(409, "", [], { detail: "too early" }))).toBeNull();
    expect(sessionFromConflict(new Error("x"))).toBeNull();
  });

  it("explains a bad link without technical detail", () => {
    expect(describeError(new ApiError(401, "unauthorized", [], null))).toMatch(/link is not valid/);
  });
});

describe("reportSubmitError", () => {
  function record() {
    const seen: { docs: unknown[]; errors: string[]; said: string[] } = {
      docs: [],
      errors: [],
      said: [],
    };
    const handlers = {
      setDoc: (d: unknown) => seen.docs.push(d),
      setError: (m: string) => seen.errors.push(m),
      announce: (t: string, urgency: string = "polite") => seen.said.push(`${urgency}: ${t}`),
    };
    return { seen, handlers };
  }

  it("follows a 409 to the current screen without an error", () => {
    const { seen, handlers } = record();
    const doc = { step: "done" };
    reportSubmitError(new ApiError(409, "moved", [], doc), "ranking", handlers, "Moved on.");
    expect(seen).toEqual({ docs: [doc], errors: [], said: ["assertive: Moved on."] });
  });

  it("names a refusal and its reason, or a failure to send", () => {
    const { seen, handlers } = record();
    reportSubmitError(new ApiError(422, "item 3 is missing", [], null), "answers", handlers);
    reportSubmitError(new Error("the connection failed"), "ranking", handlers);
    expect(seen.errors).toEqual([
      "The answers were not accepted: item 3 is missing",
      "The ranking could not be sent: the connection failed",
    ]);
    expect(seen.said).toEqual(seen.errors.map((m) => `assertive: ${m}`));
    expect(seen.docs).toEqual([]);
  });
});
