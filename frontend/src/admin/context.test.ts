import { describe, expect, it } from "vitest";
import { ApiError, NetworkError } from "../api";
import { failureOf } from "./context";

describe("failureOf", () => {
  function recorder() {
    const seen = { loggedOut: 0 };
    return { seen, ctx: { onUnauthorized: () => (seen.loggedOut += 1) } };
  }

  it("logs out on a 401 and leaves nothing to show", () => {
    const { seen, ctx } = recorder();
    expect(failureOf(new ApiError(401, "unauthorized", [], null), ctx)).toBeNull();
    expect(seen.loggedOut).toBe(1);
  });

  it("keeps the server's message and field problems", () => {
    const { seen, ctx } = recorder();
    const problems = [{ path: "blocks.0.domain", message: "no such domain" }];
    expect(failureOf(new ApiError(422, "quick.yaml: 1 problem", problems, null), ctx)).toEqual({
      message: "quick.yaml: 1 problem",
      problems,
    });
    expect(failureOf(new ApiError(403, "forbidden", [], null), ctx)?.message).toBe("forbidden");
    expect(seen.loggedOut).toBe(0);
  });

  it("describes a lost connection and anything thrown", () => {
    const { ctx } = recorder();
    expect(failureOf(new NetworkError("no answer from the server"), ctx)).toEqual({
      message: "no answer from the server",
      problems: [],
    });
    expect(failureOf("odd", ctx)).toEqual({ message: "odd", problems: [] });
  });
});
