import { describe, expect, it } from "vitest";
import {
  BoardError,
  filledCount,
  isComplete,
  newBoard,
  nudge,
  place,
  pool,
  rankingMostPreferredFirst,
  reset,
  restore,
  slotLabel,
  rankOfSlot,
  slotOfRank,
  nextUnranked,
  slotOf,
  unplace,
} from "./rankBoard";

const items = ["a", "b", "c"];

describe("rank board", () => {
  it("starts with every item in the pool and every slot empty", () => {
    const b = newBoard(items);
    expect(b.slots).toEqual([null, null, null]);
    expect(pool(b)).toEqual(items);
    expect(isComplete(b)).toBe(false);
  });

  it("rejects duplicate items and impossible slot counts", () => {
    expect(() => newBoard(["a", "a"])).toThrow(BoardError);
    expect(() => newBoard(items, 0)).toThrow(/slot count/);
    expect(() => newBoard(items, 4)).toThrow(/slot count/);
  });

  it("places from the pool and keeps the pool in offer order", () => {
    const b = place(newBoard(items), "b", 2);
    expect(b.slots).toEqual([null, null, "b"]);
    expect(pool(b)).toEqual(["a", "c"]);
    expect(slotOf(b, "b")).toBe(2);
  });

  it("swaps when a placed item moves onto an occupied slot", () => {
    let b = place(newBoard(items), "a", 0);
    b = place(b, "b", 2);
    b = place(b, "a", 2);
    expect(b.slots).toEqual(["b", null, "a"]);
  });

  it("sends the occupant back to the pool when a pool item takes its slot", () => {
    let b = place(newBoard(items), "a", 1);
    b = place(b, "c", 1);
    expect(b.slots).toEqual([null, "c", null]);
    expect(pool(b)).toEqual(["a", "b"]);
  });

  it("never loses or duplicates an item over any sequence of moves", () => {
    let b = newBoard(items);
    const moves: Array<[string, number | null]> = [
      ["a", 0],
      ["b", 0],
      ["c", 2],
      ["a", 2],
      ["b", null],
      ["c", 1],
      ["b", 1],
      ["a", 0],
    ];
    for (const [id, slot] of moves) {
      b = slot === null ? unplace(b, id) : place(b, id, slot);
      const placed = b.slots.filter((s): s is string => s !== null);
      expect(new Set(placed).size).toBe(placed.length);
      expect([...placed, ...pool(b)].sort()).toEqual(items);
    }
  });

  it("rejects unknown items and slots", () => {
    const b = newBoard(items);
    expect(() => place(b, "z", 0)).toThrow(/unknown item z/);
    expect(() => place(b, "a", 3)).toThrow(/slot 3/);
    expect(() => place(b, "a", -1)).toThrow(/slot -1/);
  });

  it("unplace is a no-op for an item in the pool and returns the same state", () => {
    const b = newBoard(items);
    expect(unplace(b, "a")).toBe(b);
  });

  it("nudges a placed item left and right, swapping with its neighbour", () => {
    let b = place(place(newBoard(items), "a", 0), "b", 1);
    b = nudge(b, "a", 1);
    expect(b.slots).toEqual(["b", "a", null]);
    expect(nudge(place(newBoard(items), "a", 0), "a", -1).slots).toEqual(["a", null, null]);
  });

  it("nudges a pool item into the nearest empty slot from the side it enters", () => {
    const b = place(newBoard(items), "a", 0);
    expect(nudge(b, "b", 1).slots).toEqual(["a", "b", null]);
    expect(nudge(b, "b", -1).slots).toEqual(["a", null, "b"]);
  });

  it("reports the ranking most preferred first: the rightmost slot leads", () => {
    let b = newBoard(items);
    b = place(b, "c", 0); // lowest
    b = place(b, "a", 1);
    b = place(b, "b", 2); // highest
    expect(isComplete(b)).toBe(true);
    expect(rankingMostPreferredFirst(b)).toEqual(["b", "a", "c"]);
  });

  it("refuses to produce a ranking while a slot is empty", () => {
    const b = place(newBoard(items), "a", 0);
    expect(filledCount(b)).toBe(1);
    expect(() => rankingMostPreferredFirst(b)).toThrow(/1 of 3/);
  });

  it("reset empties every slot", () => {
    const b = reset(place(place(newBoard(items), "a", 0), "b", 2));
    expect(b.slots).toEqual([null, null, null]);
    expect(pool(b)).toEqual(items);
  });

  it("restores a saved arrangement and drops anything that does not fit", () => {
    expect(restore(items, ["c", null, "a"]).slots).toEqual(["c", null, "a"]);
    // a foreign id, and a duplicate, are ignored
    expect(restore(items, ["x", "a", "a"]).slots).toEqual([null, "a", null]);
    // a draft for a query of a different size is discarded
    expect(restore(items, ["a", "b"]).slots).toEqual([null, null, null]);
  });

  it("labels slots with the export's ranks: the rightmost is rank 1, most preferred", () => {
    expect(slotLabel(0, 3)).toBe("Rank 3 · least preferred");
    expect(slotLabel(1, 3)).toBe("Rank 2");
    expect(slotLabel(2, 3)).toBe("Rank 1 · most preferred");
    expect([0, 1, 2].map((s) => rankOfSlot(s, 3))).toEqual([3, 2, 1]);
    expect([1, 2, 3, 4, 0].map((r) => slotOfRank(r, 3))).toEqual([2, 1, 0, -1, -1]);
  });

  it("agrees with the wire order: rank r is entry r of the most-preferred-first list", () => {
    let b = newBoard(items);
    b = place(place(place(b, "a", slotOfRank(1, 3)), "b", slotOfRank(2, 3)), "c", slotOfRank(3, 3));
    expect(rankingMostPreferredFirst(b)).toEqual(["a", "b", "c"]);
  });

  it("sends focus to the next unranked item after a placement from the pool", () => {
    const four = ["a", "b", "c", "d"];
    const b0 = newBoard(four);
    const b1 = place(b0, "b", 0);
    expect(nextUnranked(b0, b1, "b")).toBe("c");
    const b2 = place(b1, "d", 1);
    // wraps around to the first unranked one
    expect(nextUnranked(b1, b2, "d")).toBe("a");
    const b3 = place(place(b2, "a", 2), "c", 3);
    expect(nextUnranked(place(b2, "a", 2), b3, "c")).toBeNull();
    // a move within the slots keeps focus on the moved item
    expect(nextUnranked(b3, place(b3, "c", 0), "c")).toBe("c");
  });
});
