/**
 * Sending what the ranking screen produces: the ranking of the query (resent as it was when
 * a reload finds it pressed but never acknowledged), or the end of the trial. The events of
 * the query go first, so the server sees them in the order they happened; the viewer is
 * stopped, and its last record sent, before the request.
 */
import { useCallback, useEffect, useRef } from "react";
import type { RankingIn } from "../../api";
import { useAnnounce } from "../../components/LiveRegion";
import { type Draft, type PendingSubmit, prune, saveDraft, uuid4 } from "../../lib/draft";
import { type BoardState, isComplete, rankingMostPreferredFirst } from "../../lib/rankBoard";
import {
  type ParticipantContext,
  describeError,
  reportSubmitError,
  sessionFromConflict,
} from "../context";
import type { QueryClock } from "./useQueryClock";
import type { ViewingRecords } from "./useViewingRecords";

export type Busy = "submit" | "finish" | null;

export function useRankingSubmit({
  ctx,
  queryId,
  screenId,
  board,
  plays,
  unacknowledged,
  clock,
  views,
  draftOf,
  setPending,
  setBusy,
  setError,
  closeConfirm,
}: {
  ctx: ParticipantContext;
  queryId: string;
  screenId: string;
  board: BoardState;
  plays: Record<string, number>;
  /** The submit a reload found pressed but not acknowledged. */
  unacknowledged: PendingSubmit | null | undefined;
  clock: QueryClock;
  views: ViewingRecords;
  draftOf: (pendingSubmit: PendingSubmit | null, elapsedMs?: number) => Draft;
  setPending: (pending: PendingSubmit | null) => void;
  setBusy: (busy: Busy) => void;
  setError: (message: string | null) => void;
  closeConfirm: () => void;
}): { submit: (resume: PendingSubmit | null) => Promise<void>; finishTrial: () => Promise<void> } {
  const announce = useAnnounce();
  const { elapsed, timing } = clock;
  const { stop: stopRecording, resume: resumeRecording } = views;

  const submit = useCallback(
    async (resume: PendingSubmit | null): Promise<void> => {
      let body: PendingSubmit;
      if (resume) {
        body = resume;
      } else {
        if (!isComplete(board)) return;
        body = {
          client_event_id: uuid4(),
          ranking: rankingMostPreferredFirst(board),
          plays,
          elapsed_ms: elapsed(),
          timing: timing(),
        };
      }
      stopRecording();
      setPending(body);
      setBusy("submit");
      setError(null);
      // The draft holds the submit before it is sent, so a reload resends the same event id.
      saveDraft(ctx.storage, ctx.token, screenId, draftOf(body, body.elapsed_ms));
      announce("Submitting your ranking…");
      try {
        // Favorite changes and plays go first, so the server sees events in the order they happened.
        await ctx.outbox.idle();
        const request: RankingIn = { query_id: queryId, ...body };
        const next = await ctx.send(() => ctx.api.submitRanking(request));
        // For the browser benchmark (benchmarks/clips_ready.py): time to the next clips.
        performance.mark("preflab:ranking-acknowledged", {
          detail: { query_id: next.query?.id ?? null },
        });
        prune(ctx.storage, ctx.token, null);
        announce(
          next.step === "ranking"
            ? "Ranking received. Here is the next query."
            : "Ranking received. This trial is over.",
        );
        ctx.setDoc(next);
      } catch (e) {
        resumeRecording();
        setBusy(null);
        setPending(null);
        reportSubmitError(
          e,
          "ranking",
          { setDoc: ctx.setDoc, setError, announce },
          "The study had already moved on; showing the current screen.",
        );
      }
    },
    [
      announce,
      board,
      ctx,
      draftOf,
      elapsed,
      timing,
      plays,
      queryId,
      screenId,
      stopRecording,
      resumeRecording,
      setPending,
      setBusy,
      setError,
    ],
  );

  // A submit pressed before a reload (or a closed tab) and never acknowledged is resent as it was.
  const resumed = useRef(false);
  useEffect(() => {
    if (resumed.current || !unacknowledged) return;
    resumed.current = true;
    void submit(unacknowledged);
  }, [unacknowledged, submit]);

  const finishTrial = async (): Promise<void> => {
    closeConfirm();
    stopRecording();
    setBusy("finish");
    setError(null);
    try {
      await ctx.outbox.idle();
      const next = await ctx.send(() => ctx.api.finishTrial());
      prune(ctx.storage, ctx.token, null);
      announce("Trial finished.");
      ctx.setDoc(next);
    } catch (e) {
      resumeRecording();
      setBusy(null);
      const current = sessionFromConflict(e);
      if (current && current.step !== "ranking") {
        ctx.setDoc(current);
        return;
      }
      const message = `The trial could not be finished yet: ${describeError(e)}`;
      setError(message);
      announce(message, "assertive");
    }
  };

  return { submit, finishTrial };
}
