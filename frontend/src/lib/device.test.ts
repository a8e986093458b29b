import { describe, expect, it } from "vitest";
import { type BrowserEnv, deviceReport, pointers, requirementsMet } from "./device";

function env(over: Partial<BrowserEnv> & { media?: string[] } = {}): BrowserEnv {
  const media = over.media ?? [];
  return {
    innerWidth: 1280,
    innerHeight: 800,
    matchMedia: (q) => ({ matches: media.includes(q) }),
    maxTouchPoints: 0,
    canPlayType: (t) => (t.startsWith("video/mp4") ? "probably" : ""),
    userAgent: "test",
    ...over,
  };
}

describe("device checks", () => {
  it("names a fine pointer mouse and a coarse one or touch points touch", () => {
    expect(pointers(env({ media: ["(pointer: fine)", "(any-pointer: fine)"] }))).toEqual(["mouse"]);
    expect(pointers(env({ media: ["(pointer: coarse)"] }))).toEqual(["touch"]);
    expect(pointers(env({ maxTouchPoints: 5 }))).toEqual(["touch"]);
    // A laptop with a touch screen: a fine primary pointer and a coarse second one.
    expect(pointers(env({ media: ["(pointer: fine)", "(any-pointer: coarse)"] }))).toEqual([
      "mouse",
      "touch",
    ]);
    expect(pointers(env({ matchMedia: undefined }))).toEqual([]);
  });

  it("reports what the server asks for", () => {
    const report = deviceReport(
      env({ innerWidth: 1023.6, media: ["(pointer: fine)"] }),
      'video/mp4; codecs="avc1.4D401F"',
      true,
    );
    expect(report).toEqual({
      viewport_width: 1023,
      viewport_height: 800,
      pointer: ["mouse"],
      can_play: true,
      clip_loaded: true,
      user_agent: "test",
    });
    expect(deviceReport(env(), "video/webm", null).can_play).toBe(false);
  });

  it("says which requirement is met", () => {
    const need = {
      min_width: 1024,
      min_height: 600,
      pointer: ["mouse" as const],
      test_clip_url: "/t.mp4",
    };
    const report = deviceReport(env({ innerWidth: 800, maxTouchPoints: 2 }), "video/mp4", false);
    expect(requirementsMet(need, report)).toEqual({
      size: false,
      pointer: false,
      format: true,
      clip: false,
    });
    expect(
      requirementsMet({ ...need, min_width: 0, min_height: 0, test_clip_url: null }, report),
    ).toMatchObject({ size: null, clip: null });
  });
});
