import { describe, expect, it } from "vitest";
import { countByFilter, filterParticipants, kindOf } from "./participantFilter";

const real = { id: 1, simulated: false, preview: false, excluded_at: null };
const pilot = { id: 2, simulated: true, preview: false, excluded_at: null };
const preview = { id: 3, simulated: false, preview: true, excluded_at: null };
const excluded = { id: 4, simulated: false, preview: false, excluded_at: "2026-12-15T01:00:00Z" };
const everyone = [real, pilot, preview, excluded];

describe("participant filter", () => {
  it("gives each participant one kind; a preview is never real", () => {
    expect(everyone.map(kindOf)).toEqual(["real", "simulated", "preview", "real"]);
  });

  it("lists each kind, and the excluded ones whatever their kind", () => {
    const ids = (f: Parameters<typeof filterParticipants>[1]) =>
      filterParticipants(everyone, f).map((p) => p.id);
    expect(ids("all")).toEqual([1, 2, 3, 4]);
    expect(ids("real")).toEqual([1, 4]);
    expect(ids("simulated")).toEqual([2]);
    expect(ids("preview")).toEqual([3]);
    expect(ids("excluded")).toEqual([4]);
  });

  it("counts what each filter would list", () => {
    expect(countByFilter(everyone)).toEqual({
      all: 4,
      real: 2,
      simulated: 1,
      preview: 1,
      excluded: 1,
    });
  });
});
