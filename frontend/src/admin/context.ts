/**
 * What every dashboard screen gets from the app shell (the researcher API,
 * navigation, logging out), and the two hooks through which the screens call
 * the API: `useApi` for one request at a time, `usePolling` for live data.
 * Both treat failures the same way, here only: a 401 means the token stopped
 * working (revoked), so the dashboard goes back to the login form; anything
 * else becomes a message, with the server's field problems, for the screen.
 */
import { useCallback, useEffect, useState } from "react";
import { ApiError, type FieldProblem, type ResearcherApi } from "../api";
import type { AdminView } from "../route";

export interface AdminContext {
  api: ResearcherApi;
  navigate: (view: AdminView) => void;
  /** The token stopped working (revoked): back to the login form. */
  onUnauthorized: () => void;
}

/** Why a request failed, as a screen shows it. */
export interface RequestError {
  message: string;
  /** The fields the server named (e.g. the problems of a protocol); may be empty. */
  problems: FieldProblem[];
}

/** A request as a screen makes it: given the API, give its answer. */
export type ApiCall<T> = (api: ResearcherApi) => Promise<T>;

/** The failure as the screen shows it, or null when it was a 401 (handled by logging out). */
export function failureOf(
  error: unknown,
  ctx: Pick<AdminContext, "onUnauthorized">,
): RequestError | null {
  if (error instanceof ApiError && error.status === 401) {
    ctx.onUnauthorized();
    return null;
  }
  if (error instanceof ApiError) return { message: error.message, problems: error.problems };
  return { message: error instanceof Error ? error.message : String(error), problems: [] };
}

/**
 * Make requests for a screen: `run(call)` gives the answer, or undefined when
 * the request failed; then `error` says why (cleared by the next success).
 */
export function useApi(ctx: AdminContext): {
  run: <T>(call: ApiCall<T>) => Promise<T | undefined>;
  error: RequestError | null;
  setError: (error: RequestError | null) => void;
} {
  const [error, setError] = useState<RequestError | null>(null);
  const run = useCallback(
    async <T>(call: ApiCall<T>): Promise<T | undefined> => {
      try {
        const value = await call(ctx.api);
        setError(null);
        return value;
      } catch (e) {
        setError(failureOf(e, ctx));
        return undefined;
      }
    },
    [ctx],
  );
  return { run, error, setError };
}

/**
 * Run `load` now and every `intervalMs` while the tab is visible; the
 * dashboard is "live" this way. `load` must keep its identity between renders
 * (useCallback) or it restarts the polling.
 */
export function usePolling<T>(
  ctx: AdminContext,
  load: ApiCall<T>,
  intervalMs: number,
): { data: T | null; error: string | null; reload: () => void; updatedAt: Date | null } {
  const [data, setData] = useState<T | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [updatedAt, setUpdatedAt] = useState<Date | null>(null);
  const [tick, setTick] = useState(0);

  useEffect(() => {
    let cancelled = false;
    const run = async (): Promise<void> => {
      try {
        const value = await load(ctx.api);
        if (cancelled) return;
        setData(value);
        setError(null);
        setUpdatedAt(new Date());
      } catch (e) {
        if (cancelled) return;
        const failure = failureOf(e, ctx);
        if (failure) setError(failure.message);
      }
    };
    void run();
    const timer = window.setInterval(() => {
      if (document.visibilityState === "visible") void run();
    }, intervalMs);
    return () => {
      cancelled = true;
      window.clearInterval(timer);
    };
  }, [ctx, load, intervalMs, tick]);

  return { data, error, reload: () => setTick((t) => t + 1), updatedAt };
}
