/**
 * The device screen's checks, as the browser can make them: the window's
 * size, the input devices, whether the clips' format can play, and (in the
 * screen) whether a real test clip loads and plays. The server decides
 * whether the result meets the protocol; `requirementsMet` only says so
 * beside each line while the participant looks.
 */
import type { DeviceCheckIn, DeviceCheckOut } from "../api";

export type Pointer = DeviceCheckIn["pointer"][number];

/** What the checks read of the browser (the real one, or a test's stand-in). */
export interface BrowserEnv {
  innerWidth: number;
  innerHeight: number;
  matchMedia?: (query: string) => { matches: boolean };
  maxTouchPoints?: number;
  canPlayType: (type: string) => string;
  userAgent: string;
}

export function browserEnv(): BrowserEnv {
  const probe = document.createElement("video");
  return {
    innerWidth: window.innerWidth,
    innerHeight: window.innerHeight,
    matchMedia: typeof window.matchMedia === "function" ? (q) => window.matchMedia(q) : undefined,
    maxTouchPoints: navigator.maxTouchPoints,
    canPlayType: (type) => probe.canPlayType(type),
    userAgent: navigator.userAgent,
  };
}

/**
 * The input devices the browser has: a fine pointer (mouse, trackpad) is
 * "mouse", a coarse one or touch points are "touch". The `any-pointer`
 * queries also find the second device of a laptop with a touch screen.
 */
export function pointers(env: BrowserEnv): Pointer[] {
  const matches = (q: string): boolean => env.matchMedia?.(q).matches ?? false;
  const out: Pointer[] = [];
  if (matches("(pointer: fine)") || matches("(any-pointer: fine)")) out.push("mouse");
  if (
    matches("(pointer: coarse)") ||
    matches("(any-pointer: coarse)") ||
    (env.maxTouchPoints ?? 0) > 0
  ) {
    out.push("touch");
  }
  return out;
}

/** The report the server takes; `clipLoaded` is null when no test clip is asked for. */
export function deviceReport(
  env: BrowserEnv,
  clipType: string,
  clipLoaded: boolean | null,
): Omit<DeviceCheckIn, "leave"> {
  return {
    viewport_width: Math.max(0, Math.floor(env.innerWidth)),
    viewport_height: Math.max(0, Math.floor(env.innerHeight)),
    pointer: pointers(env),
    // "probably" or "maybe": the browser says it can try; the test clip shows whether it does.
    can_play: env.canPlayType(clipType) !== "",
    clip_loaded: clipLoaded,
    user_agent: env.userAgent.slice(0, 500),
  };
}

export const POINTER_NAMES: Record<Pointer, string> = {
  mouse: "a mouse or trackpad",
  touch: "a touch screen",
};

/** Per requirement, whether the report meets it (null: the protocol does not ask). */
export function requirementsMet(
  need: Pick<DeviceCheckOut, "min_width" | "min_height" | "pointer" | "test_clip_url">,
  report: Omit<DeviceCheckIn, "leave">,
): { size: boolean | null; pointer: boolean; format: boolean; clip: boolean | null } {
  const sized = need.min_width > 0 || need.min_height > 0;
  return {
    size: sized
      ? report.viewport_width >= need.min_width && report.viewport_height >= need.min_height
      : null,
    pointer: report.pointer.some((p) => need.pointer.includes(p)),
    format: report.can_play,
    clip: need.test_clip_url ? report.clip_loaded === true : null,
  };
}
