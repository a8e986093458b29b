import { describe, expect, it } from "vitest";
import { extentWithErrors, formatNumber, linear, niceTicks, rangeTicks } from "./chart";

describe("chart axes", () => {
  it("covers the error bars, not just the means", () => {
    expect(
      extentWithErrors([
        { mean: 1, se: 0.5 },
        { mean: 3, se: null },
      ]),
    ).toEqual({ min: 0.5, max: 3 });
    expect(extentWithErrors([])).toEqual({ min: 0, max: 1 });
    expect(extentWithErrors([{ mean: 2, se: 0 }])).toEqual({ min: 1.5, max: 2.5 });
  });

  it("labels a fixed scale at its minimum, where its bars start", () => {
    expect(rangeTicks({ min: 1, max: 7 })).toEqual([1, 2, 3, 4, 5, 6, 7]);
    expect(rangeTicks({ min: 0, max: 8 })[0]).toBe(0);
    const wide = rangeTicks({ min: 1, max: 100 });
    expect([wide[0], wide.at(-1)]).toEqual([1, 100]);
    expect(wide.length).toBeLessThan(10);
  });

  it("chooses 1-2-5 ticks that cover the extent", () => {
    expect(niceTicks({ min: 0, max: 8 }, 4)).toEqual([0, 2, 4, 6, 8]);
    const ticks = niceTicks({ min: -0.13, max: 0.42 }, 5);
    expect(ticks[0]).toBeLessThanOrEqual(-0.13);
    expect(ticks.at(-1)).toBeGreaterThanOrEqual(0.42);
    expect(ticks).toEqual([-0.2, 0, 0.2, 0.4, 0.6]);
  });

  it("maps linearly, including reversed pixel ranges for y axes", () => {
    const y = linear({ min: 0, max: 10 }, 200, 0);
    expect(y(0)).toBe(200);
    expect(y(5)).toBe(100);
    expect(y(10)).toBe(0);
  });

  it("formats numbers compactly", () => {
    expect(formatNumber(0.12345)).toBe("0.12");
    expect(formatNumber(5.55)).toBe("5.5");
    expect(formatNumber(0.001)).toBe("1.0e-3");
    expect(formatNumber(Number.NaN)).toBe("–");
  });
});
