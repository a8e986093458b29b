import { describe, expect, it } from "vitest";
import { ApiError } from "../api";
import { describeError, sessionFromConflict } from "./context";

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
