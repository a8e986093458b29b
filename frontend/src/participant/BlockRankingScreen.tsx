/**
 * The forced ranking of a block's trials, shown as "Trial 1/2/3" (never by
 * algorithm), on the same drag-to-rank widget as the candidates. Each trial's
 * box reminds the participant which it was: its variant and task, how many
 * rankings they made, and the favorite they kept, which can be played again
 * in the viewer above. Produces `{ranking: [trial ids, most preferred first]}`.
 */
import { useEffect, useMemo, useState, useSyncExternalStore } from "react";
import type { BlockRankingTrial, SessionDocument } from "../api";
import { Viewer, type ViewerItem, syntheticName, viewerUrl } from "../components/Viewer";
import { FormFooter } from "../components/FormFooter";
import { DragBoard } from "../components/dnd";
import { useAnnounce } from "../components/LiveRegion";
import { type BoardItem, RankBoardView, applyDrop } from "../components/RankBoardView";
import { loadDraft, prune, saveDraft } from "../lib/draft";
import { mediaUrlOf } from "../lib/stimulus";
import {
  type BoardState,
  filledCount,
  isComplete,
  rankingMostPreferredFirst,
  reset,
  restore,
  slotLabel,
} from "../lib/rankBoard";
import { type ParticipantContext, reportSubmitError } from "./context";

export function BlockRankingScreen({
  doc,
  ctx,
}: {
  doc: SessionDocument;
  ctx: ParticipantContext;
}) {
  const announce = useAnnounce();
  const trials = doc.block_ranking?.trials ?? [];
  const screenId = `block_ranking:${doc.block?.index ?? "?"}`;
  const ids = useMemo(() => trials.map((t) => t.id), [trials]);
  const [board, setBoard] = useState<BoardState | null>(() =>
    ids.length > 0 ? restore(ids, loadDraft(ctx.storage, ctx.token, screenId)?.slots ?? []) : null,
  );
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const [viewer, setViewer] = useState<ViewerItem | null>(null);
  useSyncExternalStore(ctx.clips.subscribe, ctx.clips.getVersion);

  // The favorites' clips load at once, so "Play its favorite" plays without waiting.
  useEffect(() => {
    ctx.clips.preload(trials.map((t) => mediaUrlOf(t.favorite)));
  }, [ctx, trials]);

  const viewerClipOf = (item: ViewerItem) => {
    const url = viewerUrl(item);
    return url ? ctx.clips.get(url) : undefined;
  };

  const playFavorite = (t: BlockRankingTrial): void => {
    if (!t.favorite) return;
    setViewer((v) => ({
      kind: "favorite",
      title: `${t.label}: your favorite`,
      candidate_id: null,
      trajectory_id: t.favorite?.trajectory_id as number,
      stimulus: t.favorite?.stimulus ?? null,
      play_count: (v?.play_count ?? 0) + 1,
    }));
    announce(`Playing the favorite of ${t.label}.`);
  };

  useEffect(() => {
    prune(ctx.storage, ctx.token, screenId);
  }, [ctx, screenId]);
  useEffect(() => {
    if (board) {
      saveDraft(ctx.storage, ctx.token, screenId, {
        slots: [...board.slots],
        plays: {},
        elapsed_ms: 0,
        pending_submit: null,
      });
    }
  }, [ctx, screenId, board]);

  if (!board) {
    return (
      <main className="page narrow" data-step="block_ranking">
        <h1>Rank the trials</h1>
        <p role="alert">The trials of this block could not be loaded.</p>
        <button type="button" onClick={() => void ctx.refresh()}>
          Try again
        </button>
      </main>
    );
  }

  const items = new Map<string, BoardItem>(
    trials.map((t) => [
      t.id,
      {
        id: t.id,
        label: t.label,
        rankable: true,
        detail: <TrialReminder trial={t} />,
        footer:
          t.favorite?.stimulus && !busy ? (
            <button
              type="button"
              className="play-favorite"
              data-testid="play-trial-favorite"
              onClick={() => playFavorite(t)}
            >
              ▶ Play its favorite
            </button>
          ) : undefined,
      },
    ]),
  );
  const change = (next: BoardState, announcement: string): void => {
    setBoard(next);
    setError(null);
    announce(announcement);
  };

  const submit = async (): Promise<void> => {
    if (!isComplete(board)) return;
    setBusy(true);
    setError(null);
    try {
      const next = await ctx.send(() =>
        ctx.api.submitBlockRanking(rankingMostPreferredFirst(board)),
      );
      prune(ctx.storage, ctx.token, null);
      announce("Ranking received.");
      ctx.setDoc(next);
    } catch (e) {
      setBusy(false);
      reportSubmitError(e, "ranking", { setDoc: ctx.setDoc, setError, announce });
    }
  };

  const complete = isComplete(board);
  return (
    <main className="page block-ranking" data-step="block_ranking">
      <h1>{doc.block_ranking?.title || "Which trials did you prefer?"}</h1>
      {doc.block_ranking?.prompt && <p className="task-prompt">{doc.block_ranking.prompt}</p>}
      <p>
        Put the trial you liked <strong>least on the left</strong> and the one you liked{" "}
        <strong>most on the right</strong>.
      </p>
      {viewer && (
        <div className="block-viewer">
          <Viewer
            item={viewer}
            clip={viewerClipOf(viewer)}
            onRetry={(url) => ctx.clips.retry(url)}
          />
        </div>
      )}
      <DragBoard
        onDrop={(itemId, zone) => {
          const result = applyDrop(board, itemId, zone, items);
          if (result) change(result.board, result.announcement);
        }}
        itemLabel={(id) => items.get(id)?.label ?? id}
        zoneLabel={(zone) =>
          zone === "pool"
            ? "the unranked row"
            : slotLabel(Number(zone.split(":")[1]), board.slots.length).toLowerCase()
        }
        renderOverlay={(id) => (
          <div className="box overlay" aria-hidden="true">
            <span className="box-label">{items.get(id)?.label}</span>
          </div>
        )}
      >
        <RankBoardView
          board={board}
          items={items}
          testIds={{ item: "block-item", slot: "block-slot", itemIdAttr: "data-trial-id" }}
          onChange={change}
          onBlocked={(message) => announce(message, "assertive")}
          poolTitle="Trials of this block"
          helpId="block-help"
          disabled={busy}
        />
      </DragBoard>
      <p id="block-help" className="keys-help">
        Keyboard: Tab to a trial, <kbd>1</kbd>–<kbd>{board.slots.length}</kbd> give it that rank (1
        = most preferred), <kbd>0</kbd> takes it out, <kbd>←</kbd> <kbd>→</kbd> shift it.
      </p>
      <FormFooter
        error={error}
        secondary={{
          testId: "reset",
          label: "Reset",
          disabled: busy || filledCount(board) === 0,
          onClick: () => change(reset(board), "All trials are back in the unranked row."),
        }}
        hint={{
          id: "block-submit-hint",
          text: complete
            ? "Ready to submit."
            : `Fill every rank to submit (${filledCount(board)} of ${board.slots.length} filled).`,
        }}
        primary={{
          testId: "submit",
          label: "Submit ranking",
          busyLabel: "Sending…",
          busy,
          disabled: !complete || busy,
          onClick: () => void submit(),
        }}
      />
    </main>
  );
}

/** What a trial's box says about it, so the participant can tell the trials apart. */
function TrialReminder({ trial }: { trial: BlockRankingTrial }) {
  return (
    <span className="box-detail trial-reminder" data-testid="trial-reminder">
      <strong data-testid="trial-variant">{trial.variant}</strong>
      {trial.prompt && <span className="trial-prompt">{trial.prompt}</span>}
      <span className="trial-facts">
        {trial.rankings} ranking{trial.rankings === 1 ? "" : "s"}
        {" · "}
        <span data-testid="trial-favorite">
          {trial.favorite
            ? trial.favorite.clip_url || trial.favorite.stimulus
              ? "you kept a favorite"
              : `your favorite: ${syntheticName(trial.favorite.trajectory_id)}`
            : "no favorite kept"}
        </span>
      </span>
    </span>
  );
}
