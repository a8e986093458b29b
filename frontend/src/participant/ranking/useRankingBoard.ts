/**
 * The state of the ranking screen's board and what the participant does with it: the
 * arrangement of the boxes, the play counts, the favorite, the viewer, the submit. The
 * screen as a reload must find it (with a submit not yet acknowledged) is kept in the
 * draft; the query's clips (and the next trial's first ones, once known) are preloaded
 * as soon as it arrives.
 */
import { useCallback, useEffect, useMemo, useRef, useState, useSyncExternalStore } from "react";
import type { FavoriteOut, SessionDocument } from "../../api";
import { useAnnounce } from "../../components/LiveRegion";
import { applyDrop } from "../../components/RankBoardView";
import { type Draft, type PendingSubmit, loadDraft, prune, saveDraft } from "../../lib/draft";
import { type BoardState, filledCount, isComplete, reset, restore } from "../../lib/rankBoard";
import { mediaUrlOf, nounOf, stimulusOf } from "../../lib/stimulus";
import { submitHint, unwatchedCandidates } from "../../lib/viewing";
import type { ParticipantContext } from "../context";
import { candidateItems, isReady } from "./candidateItems";
import { FAVORITE_ZONE, candidateLabel } from "./labels";
import { usePlayer } from "./usePlayer";
import { useQueryClock } from "./useQueryClock";
import { type Busy, useRankingSubmit } from "./useRankingSubmit";
import { useViewingRecords } from "./useViewingRecords";

export function useRankingBoard(doc: SessionDocument, ctx: ParticipantContext) {
  const query = doc.query as NonNullable<SessionDocument["query"]>;
  const announce = useAnnounce();
  const screenId = `query:${query.id}`;
  const ids = useMemo(() => query.candidates.map((c) => c.id), [query]);
  const byId = useMemo(() => new Map(query.candidates.map((c) => [c.id, c])), [query]);
  const labels = useMemo(
    () => new Map(query.candidates.map((c, i) => [c.id, candidateLabel(i)])),
    [query],
  );

  // What this screen had before a reload, if anything.
  const initial = useMemo(() => loadDraft(ctx.storage, ctx.token, screenId), [ctx, screenId]);
  const [board, setBoard] = useState<BoardState>(() => restore(ids, initial?.slots ?? []));
  const [plays, setPlays] = useState<Record<string, number>>(() => ({
    ...Object.fromEntries(ids.map((id) => [id, 0])),
    ...(initial?.plays ?? {}),
  }));
  const [favorite, setFavorite] = useState<FavoriteOut | null>(doc.favorite);
  const [pending, setPending] = useState<PendingSubmit | null>(initial?.pending_submit ?? null);
  const [busy, setBusy] = useState<Busy>(null);
  const [confirmFinish, setConfirmFinish] = useState(false);
  const submitButton = useRef<HTMLButtonElement>(null);
  const [error, setError] = useState<string | null>(null);
  const clock = useQueryClock(query.id, initial?.elapsed_ms ?? 0);
  const views = useViewingRecords(ctx, initial?.viewing);
  const { elapsed } = clock;
  const { viewing } = views;

  // Re-render on clip progress.
  useSyncExternalStore(ctx.clips.subscribe, ctx.clips.getVersion);

  // Preload every clip of the query (and the favorite) as soon as the query arrives, then
  // those of the next trial's first query once the server knows them.
  useEffect(() => {
    const urls = [...query.candidates.map(mediaUrlOf), mediaUrlOf(doc.favorite)];
    const ahead = doc.prefetch_urls ?? [];
    ctx.clips.release([...urls, ...ahead]);
    ctx.clips.preload(urls);
    ctx.clips.preload(ahead, { ahead: true });
    prune(ctx.storage, ctx.token, screenId);
  }, [ctx, query, doc.favorite, doc.prefetch_urls, screenId]);

  useEffect(() => {
    const url = mediaUrlOf(favorite);
    if (url) ctx.clips.preload([url]);
  }, [ctx, favorite]);

  /** The screen as a reload must find it, with the submit that is not yet acknowledged. */
  const draftOf = useCallback(
    (pendingSubmit: PendingSubmit | null, elapsedMs: number = elapsed()): Draft => ({
      slots: [...board.slots],
      plays,
      elapsed_ms: elapsedMs,
      pending_submit: pendingSubmit,
      viewing,
    }),
    [board, plays, elapsed, viewing],
  );

  // Keep the draft current, and save the time spent when the page goes away.
  useEffect(() => {
    const save = (): void => saveDraft(ctx.storage, ctx.token, screenId, draftOf(pending));
    save();
    window.addEventListener("pagehide", save);
    return () => window.removeEventListener("pagehide", save);
  }, [ctx, screenId, draftOf, pending]);

  const allReady = query.candidates.every((c) => isReady(ctx, c));
  const hasClips = query.candidates.some((c) => stimulusOf(c) !== null);
  if (allReady && hasClips) clock.clipsReady();
  // One domain per trial: every candidate is of the same kind.
  const kind = stimulusOf(query.candidates[0])?.kind;
  const noun = nounOf(kind);
  const unwatched = query.require_full_view
    ? unwatchedCandidates(query.candidates, viewing.ended)
    : [];
  const items = candidateItems({
    candidates: query.candidates,
    labels,
    favorite,
    unwatched,
    requireFullView: query.require_full_view,
    noun,
    ctx,
    announce,
  });

  const player = usePlayer({
    ctx,
    byId,
    labels,
    favorite,
    onPlay: clock.played,
    onCandidatePlayed: (id) => setPlays((p) => ({ ...p, [id]: (p[id] ?? 0) + 1 })),
    setError,
  });

  const makeFavorite = (candidateId: string): void => {
    const c = byId.get(candidateId);
    if (!c) return;
    const label = labels.get(candidateId) as string;
    if (favorite && favorite.trajectory_id === c.trajectory_id) {
      announce(`${label} is already your favorite.`);
      return;
    }
    const replacing = favorite !== null;
    setFavorite({
      candidate_id: c.id,
      trajectory_id: c.trajectory_id,
      clip_url: c.clip_url,
      stimulus: c.stimulus,
    });
    ctx.outbox.push(`the favorite ${label}`, () => ctx.api.setFavorite(candidateId));
    announce(`${label} is now your favorite${replacing ? ", replacing the previous one" : ""}.`);
  };

  const changeBoard = (next: BoardState, announcement: string): void => {
    setBoard(next);
    setError(null);
    announce(announcement);
  };

  const onDrop = (itemId: string, zone: string): void => {
    if (busy) return;
    if (zone === FAVORITE_ZONE) {
      makeFavorite(itemId);
      return;
    }
    const item = items.get(itemId);
    if (item && !item.rankable) {
      announce(item.blockedReason ?? "", "assertive");
      return;
    }
    const result = applyDrop(board, itemId, zone, items);
    if (result) changeBoard(result.board, result.announcement);
  };

  const { submit, finishTrial } = useRankingSubmit({
    ctx,
    queryId: query.id,
    screenId,
    board,
    plays,
    unacknowledged: initial?.pending_submit,
    clock,
    views,
    draftOf,
    setPending,
    setBusy,
    setError,
    closeConfirm: () => setConfirmFinish(false),
  });

  const focusSubmit = (): boolean => {
    const button = submitButton.current;
    if (!button || button.disabled) return false;
    button.focus();
    return true;
  };

  return {
    board,
    items,
    labels,
    favorite,
    player,
    views,
    busy,
    error,
    confirmFinish,
    setConfirmFinish,
    submitButton,
    complete: isComplete(board),
    canSubmit: isComplete(board) && allReady && unwatched.length === 0 && busy === null,
    hint: submitHint({
      filled: filledCount(board),
      slots: board.slots.length,
      allReady,
      unwatched: unwatched.map((id) => labels.get(id) ?? id),
      sending: busy === "submit",
      kind,
    }),
    changeBoard,
    onDrop,
    makeFavorite,
    focusSubmit,
    resetBoard: () => changeBoard(reset(board), "All boxes are back in the unranked row."),
    submit,
    finishTrial,
  };
}
