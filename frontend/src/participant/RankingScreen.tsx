/**
 * The ranking screen (the paper's interface): k candidate boxes, a large
 * viewer, the ranking row (least preferred left, most preferred right,
 * numbered with the export's ranks), a Favorite box, View Predicted Best,
 * Submit / Reset / Finish this trial (which asks first). On a laptop screen
 * the viewer, the candidates, the ranking row and Submit are visible together;
 * on a phone they stack in one column.
 *
 * Produces one ranking per query: `{query_id, ranking (most preferred first),
 * client_event_id, plays, elapsed_ms, timing}`, `timing` being the moments of
 * the query on this page's performance.now() clock. Favorite changes and
 * predicted-best views are sent as they happen (through the outbox); plays
 * and the viewer's viewing records (play, pause, seek, ended with the watched
 * fraction) are held a few seconds and sent together, always before the
 * submit. When the query has `require_full_view`, Submit waits until every
 * candidate's clip has played to its end once.
 *
 * Every stimulus kind goes through the same paths (lib/stimulus.ts): a video,
 * image or audio file is preloaded and must be loaded before its box can be
 * ranked; a live item is drawn by its renderer and can be ranked at once.
 * Enter or Space on a focused box plays (or shows) it.
 */
import { useCallback, useEffect, useMemo, useRef, useState, useSyncExternalStore } from "react";
import type {
  CandidateOut,
  FavoriteOut,
  PlayEvent,
  RankingIn,
  SessionDocument,
  ViewEventIn,
} from "../api";
import { Confirm } from "../components/Confirm";
import { DragBoard, DropZone } from "../components/dnd";
import { useAnnounce } from "../components/LiveRegion";
import { type BoardItem, RankBoardView, applyDrop } from "../components/RankBoardView";
import {
  Viewer,
  type ViewerControl,
  type ViewerItem,
  type ViewReport,
  syntheticName,
  viewerUrl,
} from "../components/Viewer";
import { describeProgress, progressFraction } from "../lib/clips";
import { isTimed, mediaUrlOf, nounOf, stimulusOf, verbOf } from "../lib/stimulus";
import { type Draft, type PendingSubmit, loadDraft, prune, saveDraft, uuid4 } from "../lib/draft";
import {
  type BoardState,
  filledCount,
  isComplete,
  rankingMostPreferredFirst,
  reset,
  restore,
  slotLabel,
} from "../lib/rankBoard";
import {
  type ViewingState,
  addPlayed,
  emptyViewing,
  markEnded,
  submitHint,
  unwatchedCandidates,
  viewKey,
} from "../lib/viewing";
import {
  type ParticipantContext,
  describeError,
  reportSubmitError,
  sessionFromConflict,
} from "./context";

export const FAVORITE_ZONE = "favorite";

export function candidateLabel(index: number): string {
  return `Candidate ${String.fromCharCode(65 + index)}`;
}

export function RankingScreen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const query = doc.query;
  const trial = doc.trial;
  if (!query || !trial) {
    return (
      <main className="page narrow" data-step="ranking">
        <h1>Preparing the next query…</h1>
        <button type="button" onClick={() => void ctx.refresh()}>
          Check again
        </button>
      </main>
    );
  }
  return <RankingBoard doc={doc} ctx={ctx} />;
}

function RankingBoard({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const query = doc.query as NonNullable<SessionDocument["query"]>;
  const trial = doc.trial as NonNullable<SessionDocument["trial"]>;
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
  const [viewer, setViewer] = useState<ViewerItem | null>(null);
  const [viewerLoading, setViewerLoading] = useState<string | null>(null);
  const [pending, setPending] = useState<PendingSubmit | null>(initial?.pending_submit ?? null);
  const [busy, setBusy] = useState<"submit" | "finish" | null>(null);
  const [confirmFinish, setConfirmFinish] = useState(false);
  const submitButton = useRef<HTMLButtonElement>(null);
  const [error, setError] = useState<string | null>(null);
  const elapsedBefore = useRef(initial?.elapsed_ms ?? 0);
  const shownAt = useRef(performance.now());
  // The moments of this query on the page's clock (RankingTiming); only for this page load:
  // after a reload the query is shown again, and counted from then.
  const clipsReadyAt = useRef<number | null>(null);
  const firstPlayAt = useRef<number | null>(null);
  const playSerial = useRef(0);
  const viewerControl = useRef<ViewerControl>(null);
  // The viewing records so far; a ref as well, since several player events can come between
  // two renders and each needs the union before it.
  const viewingNow = useRef<ViewingState>(initial?.viewing ?? emptyViewing());
  const [viewing, setViewing] = useState<ViewingState>(viewingNow.current);
  // Off while a submit is under way: a record sent behind the ranking would land on the next
  // query (the viewer is stopped, and its last record sent, before the ranking goes).
  const recording = useRef(true);

  const elapsed = useCallback(
    () => Math.round(elapsedBefore.current + performance.now() - shownAt.current),
    [],
  );

  useEffect(() => {
    performance.mark("preflab:query-shown", { detail: { query_id: query.id } });
  }, [query.id]);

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

  const clipOf = (c: CandidateOut) => {
    const url = mediaUrlOf(c);
    return url ? ctx.clips.get(url) : undefined;
  };
  const isReady = (c: CandidateOut): boolean => {
    const url = mediaUrlOf(c);
    return url === null || ctx.clips.isLoaded(url);
  };
  const allReady = query.candidates.every(isReady);
  const hasClips = query.candidates.some((c) => stimulusOf(c) !== null);
  if (allReady && hasClips && clipsReadyAt.current === null) {
    clipsReadyAt.current = performance.now();
  }
  // One domain per trial: every candidate is of the same kind.
  const kind = stimulusOf(query.candidates[0])?.kind;
  const noun = nounOf(kind);
  const unwatched = query.require_full_view
    ? unwatchedCandidates(query.candidates, viewing.ended)
    : [];

  const items = new Map<string, BoardItem>(
    query.candidates.map((c) => {
      const label = labels.get(c.id) as string;
      const state = clipOf(c);
      const ready = isReady(c);
      const isFavorite = favorite !== null && favorite.trajectory_id === c.trajectory_id;
      return [
        c.id,
        {
          id: c.id,
          label,
          rankable: ready,
          data: { "data-trajectory-id": c.trajectory_id },
          blockedReason:
            state?.status === "error"
              ? `${label}'s ${noun} failed to load; use its Try again button.`
              : `${label}'s ${noun} is still loading; it can be ranked once it has loaded.`,
          badge: isFavorite ? (
            <span className="fav-badge" aria-label="(your favorite)" title="Your favorite">
              ★
            </span>
          ) : undefined,
          detail: (
            <CandidateStatus
              candidate={c}
              ctx={ctx}
              watched={query.require_full_view ? !unwatched.includes(c.id) : null}
            />
          ),
          footer:
            state?.status === "error" && mediaUrlOf(c) ? (
              <button
                type="button"
                className="retry"
                data-testid="retry-clip"
                onClick={() => {
                  const url = mediaUrlOf(c);
                  if (url) ctx.clips.retry(url);
                  announce(`Loading ${label}'s ${noun} again.`);
                }}
              >
                Try loading the {noun} again
              </button>
            ) : undefined,
        },
      ];
    }),
  );

  /** Record what the player did; the records go in batches (in order, resent through outages). */
  const recordView = useCallback(
    (r: ViewReport): void => {
      if (!recording.current) return;
      const { item } = r;
      const key =
        item.kind === "candidate" && item.candidate_id !== null
          ? viewKey("candidate", item.candidate_id)
          : viewKey(item.kind, item.trajectory_id);
      // An image or live drawing on screen is seen whole.
      const added = r.whole
        ? { state: viewingNow.current, fraction: 1 }
        : addPlayed(viewingNow.current, key, r.played, r.duration_s);
      let next = added.state;
      if (r.kind === "ended" && item.kind === "candidate" && item.candidate_id !== null) {
        next = markEnded(next, item.candidate_id);
      }
      viewingNow.current = next;
      setViewing(next);
      const round = (x: number): number => Math.round(x * 1000) / 1000;
      const event: ViewEventIn = {
        client_event_id: uuid4(),
        clip_kind: item.kind,
        ...(item.kind === "candidate" && item.candidate_id !== null
          ? { candidate_id: item.candidate_id }
          : { trajectory_id: item.trajectory_id }),
        kind: r.kind,
        position_s: round(Math.min(Math.max(r.position_s, 0), 86_400)),
        duration_s: r.duration_s === null ? null : round(r.duration_s),
        watched_fraction: round(added.fraction),
        client_time_ms: round(Math.max(0, r.client_time_ms)),
      };
      ctx.events.add({ view: event });
    },
    [ctx],
  );

  /** Stop the player and send its last record; nothing more is recorded while sending. */
  const stopRecording = useCallback((): void => {
    viewerControl.current?.stop();
    recording.current = false;
  }, []);

  /**
   * Show an item in the viewer (from the start, even if it is there already),
   * log the play (held with the viewing records, sent together), and say so.
   */
  const play = (
    shown: Omit<ViewerItem, "play_count">,
    event: PlayEvent,
    announcement: string,
  ): void => {
    playSerial.current += 1;
    if (firstPlayAt.current === null) firstPlayAt.current = performance.now();
    setViewerLoading(null);
    setViewer({ ...shown, play_count: playSerial.current });
    ctx.events.add({ play: { ...event, client_event_id: uuid4() } });
    announce(announcement);
  };

  const playCandidate = (candidateId: string): void => {
    const c = byId.get(candidateId);
    if (!c) return;
    const label = labels.get(candidateId) as string;
    const state = clipOf(c);
    const stimulus = stimulusOf(c);
    setPlays((p) => ({ ...p, [candidateId]: (p[candidateId] ?? 0) + 1 }));
    play(
      {
        kind: "candidate",
        title: label,
        candidate_id: c.id,
        trajectory_id: c.trajectory_id,
        stimulus,
      },
      { candidate_id: candidateId, kind: "candidate" },
      stimulus === null
        ? `Showing ${label}: ${syntheticName(c.trajectory_id)}.`
        : mediaUrlOf(c) === null || state?.status === "loaded"
          ? `${verbOf(stimulus.kind)} ${label}.`
          : `${label}: ${describeProgress(state)}.`,
    );
  };

  const playFavorite = (): void => {
    if (!favorite) return;
    play(
      {
        kind: "favorite",
        title: "Your favorite",
        candidate_id: null,
        trajectory_id: favorite.trajectory_id,
        stimulus: stimulusOf(favorite),
      },
      { trajectory_id: favorite.trajectory_id, kind: "favorite" },
      stimulusOf(favorite)
        ? `${verbOf(stimulusOf(favorite)?.kind)} your favorite.`
        : `Showing your favorite: ${syntheticName(favorite.trajectory_id)}.`,
    );
  };

  const playPredictedBest = async (): Promise<void> => {
    setViewerLoading("Asking for the predicted best…");
    announce("Loading the predicted best.");
    try {
      const best = await ctx.send(() => ctx.api.predictedBest());
      const bestUrl = mediaUrlOf(best);
      if (bestUrl) ctx.clips.preload([bestUrl]);
      play(
        {
          kind: "predicted_best",
          title: "Predicted best",
          candidate_id: null,
          trajectory_id: best.trajectory_id,
          stimulus: stimulusOf(best),
        },
        { trajectory_id: best.trajectory_id, kind: "predicted_best" },
        stimulusOf(best)
          ? `${verbOf(stimulusOf(best)?.kind)} the predicted best.`
          : `Predicted best: ${syntheticName(best.trajectory_id)}.`,
      );
    } catch (e) {
      setError(`The predicted best could not be loaded: ${describeError(e)}`);
    } finally {
      setViewerLoading(null);
    }
  };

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

  const submit = useCallback(
    async (resume: PendingSubmit | null): Promise<void> => {
      let body: PendingSubmit;
      if (resume) {
        body = resume;
      } else {
        if (!isComplete(board)) return;
        const round = (ms: number | null): number | null =>
          ms === null ? null : Math.round(ms * 1000) / 1000;
        body = {
          client_event_id: uuid4(),
          ranking: rankingMostPreferredFirst(board),
          plays,
          elapsed_ms: elapsed(),
          timing: {
            query_shown_ms: round(shownAt.current) as number,
            clips_ready_ms: round(clipsReadyAt.current),
            first_play_ms: round(firstPlayAt.current),
            submitted_ms: round(performance.now()) as number,
          },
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
        const request: RankingIn = { query_id: query.id, ...body };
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
        recording.current = true;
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
    [announce, board, ctx, draftOf, elapsed, plays, query.id, screenId, stopRecording],
  );

  // A submit pressed before a reload (or a closed tab) and never acknowledged is resent as it was.
  const resumed = useRef(false);
  useEffect(() => {
    if (resumed.current || !initial?.pending_submit) return;
    resumed.current = true;
    void submit(initial.pending_submit);
  }, [initial, submit]);

  const finishTrial = async (): Promise<void> => {
    setConfirmFinish(false);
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
      recording.current = true;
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

  const resetBoard = (): void => {
    changeBoard(reset(board), "All boxes are back in the unranked row.");
  };

  const complete = isComplete(board);
  const canSubmit = complete && allReady && unwatched.length === 0 && busy === null;
  const hint = submitHint({
    filled: filledCount(board),
    slots: board.slots.length,
    allReady,
    unwatched: unwatched.map((id) => labels.get(id) ?? id),
    sending: busy === "submit",
    kind,
  });
  const favoriteMatch = favorite
    ? query.candidates.findIndex((c) => c.trajectory_id === favorite.trajectory_id)
    : -1;
  const viewerMedia = viewerUrl(viewer);
  const viewerClip = viewerMedia ? ctx.clips.get(viewerMedia) : undefined;
  const helpId = `help-${query.id}`;
  const position = trial.iteration + 1;

  // The question replaces the buttons, so focus goes to its way back (and, on the way back, to
  // the button that asked); a keyboard user is never left on a button that disappeared.
  const finishButton = useRef<HTMLButtonElement>(null);
  const confirmShown = useRef(false);
  useEffect(() => {
    if (confirmFinish) {
      document
        .getElementById(`${helpId}-finish`)
        ?.closest(".confirm")
        ?.querySelector<HTMLButtonElement>("button")
        ?.focus();
    } else if (confirmShown.current) {
      finishButton.current?.focus();
    }
    confirmShown.current = confirmFinish;
  }, [confirmFinish, helpId]);

  const focusSubmit = (): boolean => {
    const button = submitButton.current;
    if (!button || button.disabled) return false;
    button.focus();
    return true;
  };

  return (
    <main
      className="page ranking"
      data-step="ranking"
      data-query-id={query.id}
      data-trial-id={trial.id}
      data-iteration={trial.iteration}
      data-variant={trial.variant}
      aria-busy={busy !== null}
    >
      <header className="trial-header">
        <h1>
          {doc.block && doc.block.n_blocks > 1
            ? `Part ${doc.block.index + 1} of ${doc.block.n_blocks} · `
            : ""}
          {trial.label || `Trial ${trial.index + 1}`}
          {doc.block ? ` of ${doc.block.n_trials}` : ""}
        </h1>
        <p className="iteration" data-testid="iteration" aria-live="polite">
          Query {position} of at most {trial.max_iterations}
          {trial.can_finish
            ? " · you may finish this trial whenever you are satisfied"
            : ` · you can finish this trial after ${trial.min_iterations} ranking${trial.min_iterations === 1 ? "" : "s"} (${trial.min_iterations - trial.iteration} to go)`}
        </p>
        {doc.progress && doc.progress.n_trials > 1 && (
          <p className="study-progress" data-testid="study-progress">
            <progress
              max={doc.progress.n_trials}
              value={doc.progress.trials_completed}
              aria-label="Trials completed"
            />{" "}
            {doc.progress.trials_completed} of {doc.progress.n_trials} trials done
          </p>
        )}
      </header>
      {trial.prompt && (
        <p className="task-prompt" data-testid="task-prompt">
          {trial.prompt}
        </p>
      )}

      <DragBoard
        onDrop={onDrop}
        itemLabel={(id) => labels.get(id) ?? id}
        zoneLabel={(zone) =>
          zone === FAVORITE_ZONE
            ? "the Favorite box"
            : zone === "pool"
              ? "the unranked row"
              : slotLabel(Number(zone.split(":")[1]), board.slots.length).toLowerCase()
        }
        renderOverlay={(id) => (
          <div className="box overlay" aria-hidden="true">
            <span className="box-label">{labels.get(id)}</span>
          </div>
        )}
      >
        {/* One grid: the viewer beside the candidates and the Favorite, the ranking row under
            both (the stage and the board take part in it with `display: contents`). */}
        <div className="ranking-layout">
          <div className="stage">
            <Viewer
              item={viewer}
              clip={viewerClip}
              loading={viewerLoading}
              onRetry={(url) => ctx.clips.retry(url)}
              onView={recordView}
              control={viewerControl}
            />
            <aside className="side" aria-label="Favorite and predicted best">
              <DropZone
                id={FAVORITE_ZONE}
                className={`favorite${favorite ? " has-favorite" : ""}`}
                testId="favorite"
                label="Favorite"
              >
                <h2 className="side-title">Favorite</h2>
                {favorite ? (
                  <div
                    className="favorite-copy"
                    data-testid="favorite-item"
                    data-trajectory-id={favorite.trajectory_id}
                  >
                    <span className="favorite-name">
                      {favoriteMatch >= 0
                        ? `Same as ${candidateLabel(favoriteMatch)}`
                        : "From an earlier query"}
                      {stimulusOf(favorite) === null && (
                        <> · {syntheticName(favorite.trajectory_id)}</>
                      )}
                    </span>
                    <button type="button" data-testid="play-favorite" onClick={playFavorite}>
                      ▶ Play favorite
                    </button>
                  </div>
                ) : (
                  <p className="favorite-empty">
                    Drag a box here, or press its ☆, to keep it for the whole trial.
                  </p>
                )}
              </DropZone>
              <div className="predicted-box">
                <button
                  type="button"
                  className="predicted"
                  data-testid="predicted-best"
                  disabled={viewerLoading !== null || !trial.can_view_predicted_best}
                  aria-describedby={
                    trial.can_view_predicted_best ? undefined : `${helpId}-predicted`
                  }
                  onClick={() => void playPredictedBest()}
                >
                  View Predicted Best
                </button>
                {!trial.can_view_predicted_best && (
                  <p className="predicted-note" id={`${helpId}-predicted`}>
                    Available after your first ranking (until then nothing is known about what you
                    prefer).
                  </p>
                )}
              </div>
            </aside>
          </div>

          <RankBoardView
            board={board}
            items={items}
            testIds={{ item: "candidate", slot: "rank-slot", itemIdAttr: "data-candidate-id" }}
            onChange={changeBoard}
            onBlocked={(message) => announce(message, "assertive")}
            onActivate={playCandidate}
            onFavorite={makeFavorite}
            onFilled={focusSubmit}
            poolTitle="Candidates (click to play)"
            helpId={helpId}
            disabled={busy !== null}
          />
        </div>
      </DragBoard>

      {error && (
        <p className="error" role="alert" data-testid="error">
          {error}
        </p>
      )}

      {confirmFinish ? (
        <Confirm
          id={`${helpId}-finish`}
          question="Finish this trial now?"
          backLabel="Keep ranking"
          onBack={() => setConfirmFinish(false)}
          confirmLabel="Finish this trial"
          confirmTestId="finish-trial-confirm"
          disabled={busy !== null}
          onConfirm={() => void finishTrial()}
        >
          You will see no more queries in it
          {complete ? "; the ranking on the screen is not sent" : ""}. Your {trial.iteration}{" "}
          submitted ranking{trial.iteration === 1 ? " is" : "s are"} kept.
        </Confirm>
      ) : (
        <div className="actions">
          <button
            type="button"
            className="secondary"
            data-testid="reset"
            onClick={resetBoard}
            disabled={busy !== null || filledCount(board) === 0}
          >
            Reset
          </button>
          <span className="submit-hint" id={`${helpId}-submit`} data-testid="submit-hint">
            {hint}
          </span>
          <button
            ref={submitButton}
            type="button"
            className="primary"
            data-testid="submit"
            disabled={!canSubmit}
            aria-describedby={`${helpId}-submit`}
            onClick={() => void submit(null)}
          >
            {busy === "submit" ? "Submitting…" : "Submit ranking"}
          </button>
          <button
            ref={finishButton}
            type="button"
            className="finish"
            data-testid="finish-trial"
            disabled={!trial.can_finish || busy !== null}
            title={
              trial.can_finish ? undefined : `Available after ${trial.min_iterations} rankings`
            }
            onClick={() => setConfirmFinish(true)}
          >
            Finish this trial
          </button>
        </div>
      )}

      <p id={helpId} className="keys-help">
        Keyboard: Tab to a box, <kbd>Enter</kbd> plays it, <kbd>1</kbd>–
        <kbd>{board.slots.length}</kbd> give it that rank (1 = most preferred), <kbd>0</kbd> takes
        it out, <kbd>←</kbd> <kbd>→</kbd> shift it, <kbd>F</kbd> makes it your favorite. After a box
        is placed, the next unranked one has the focus.
      </p>
    </main>
  );
}

function CandidateStatus({
  candidate,
  ctx,
  watched,
}: {
  candidate: CandidateOut;
  ctx: ParticipantContext;
  /** Whether the clip has played to its end (null: the protocol does not ask). */
  watched: boolean | null;
}) {
  const stimulus = stimulusOf(candidate);
  if (stimulus === null) {
    return <span className="box-detail">{syntheticName(candidate.trajectory_id)}</span>;
  }
  const timed = isTimed(stimulus.kind);
  const url = mediaUrlOf(candidate);
  const state = url ? ctx.clips.get(url) : undefined;
  if (url === null || state?.status === "loaded") {
    const what =
      stimulus.kind === "audio"
        ? "Recording"
        : stimulus.kind === "image"
          ? "Image"
          : stimulus.kind === "live"
            ? "Face"
            : "Clip";
    if (watched === true) {
      return (
        <span className="box-detail ready" data-testid="clip-watched">
          {timed
            ? stimulus.kind === "audio"
              ? "✓ Listened to the end"
              : "✓ Watched to the end"
            : "✓ Seen"}
        </span>
      );
    }
    if (watched === false) {
      return (
        <span className="box-detail">
          {what} ready ·{" "}
          {timed
            ? stimulus.kind === "audio"
              ? "not yet heard to the end"
              : "not yet watched to the end"
            : "not yet seen"}
        </span>
      );
    }
    return <span className="box-detail ready">{what} ready</span>;
  }
  if (state?.status === "error") {
    return (
      <span className="box-detail failed">
        {stimulus.kind === "audio" ? "Recording" : stimulus.kind === "image" ? "Image" : "Clip"}{" "}
        failed to load: {state.message}
      </span>
    );
  }
  const fraction = progressFraction(state);
  return (
    <span className="box-detail loading" data-testid="clip-progress">
      {describeProgress(state)}
      <progress max={1} value={fraction ?? undefined} aria-hidden="true" />
    </span>
  );
}
