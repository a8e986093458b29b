import { describe, expect, it } from "vitest";
import { problemField, problemPlace, sortProblems } from "./protocolProblems";

describe("protocol problems", () => {
  it("names the line and column when the server gives them", () => {
    expect(problemPlace({ message: "x", line: 12, column: 5 })).toBe("line 12, column 5");
    expect(problemPlace({ message: "x", line: 3, column: null })).toBe("line 3");
    expect(problemPlace({ message: "x", line: null })).toBe("");
  });

  it("reads the field from either name", () => {
    expect(problemField({ field: "blocks.0.domain", message: "x" })).toBe("blocks.0.domain");
    expect(problemField({ path: "optimizer.k", message: "x" })).toBe("optimizer.k");
    expect(problemField({ message: "x" })).toBe("");
  });

  it("orders problems as they come in the file", () => {
    const sorted = sortProblems([
      { message: "b", line: 9, column: 1 },
      { message: "file", line: null },
      { message: "a", line: 2, column: 7 },
      { message: "a0", line: 2, column: 3 },
    ]);
    expect(sorted.map((p) => p.message)).toEqual(["file", "a0", "a", "b"]);
  });
});
