/**
 * The time a query has been on screen (counting the page loads before this one, as the
 * draft kept it) and its moments on this page's performance.now() clock (RankingTiming):
 * shown, clips ready, first play. The moments are only for this page load: after a reload
 * the query is shown again, and counted from then.
 */
import { useCallback, useEffect, useRef } from "react";
import type { RankingTiming } from "../../api";

export interface QueryClock {
  /** The time on the query so far, in whole ms. */
  elapsed: () => number;
  /** The query's clips are all ready now (only the first time counts). */
  clipsReady: () => void;
  /** A play now (only the first one counts). */
  played: () => void;
  /** The moments so far, with now as the submit (rounded to µs). */
  timing: () => RankingTiming;
}

export function useQueryClock(queryId: string, elapsedBeforeMs: number): QueryClock {
  const elapsedBefore = useRef(elapsedBeforeMs);
  const shownAt = useRef(performance.now());
  const clipsReadyAt = useRef<number | null>(null);
  const firstPlayAt = useRef<number | null>(null);

  useEffect(() => {
    performance.mark("preflab:query-shown", { detail: { query_id: queryId } });
  }, [queryId]);

  const elapsed = useCallback(
    () => Math.round(elapsedBefore.current + performance.now() - shownAt.current),
    [],
  );
  const clipsReady = useCallback((): void => {
    if (clipsReadyAt.current === null) clipsReadyAt.current = performance.now();
  }, []);
  const played = useCallback((): void => {
    if (firstPlayAt.current === null) firstPlayAt.current = performance.now();
  }, []);
  const timing = useCallback((): RankingTiming => {
    const round = (ms: number | null): number | null =>
      ms === null ? null : Math.round(ms * 1000) / 1000;
    return {
      query_shown_ms: round(shownAt.current) as number,
      clips_ready_ms: round(clipsReadyAt.current),
      first_play_ms: round(firstPlayAt.current),
      submitted_ms: round(performance.now()) as number,
    };
  }, []);
  return { elapsed, clipsReady, played, timing };
}
