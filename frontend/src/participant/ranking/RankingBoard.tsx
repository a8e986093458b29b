/**
 * The ranking screen of one query: the header, the viewer beside the Favorite and the
 * predicted best, the candidates and the ranking row, the footer, and the keyboard help.
 * What it holds and does is useRankingBoard's; this is how it looks.
 */
import type { SessionDocument } from "../../api";
import { DragBoard } from "../../components/dnd";
import { useAnnounce } from "../../components/LiveRegion";
import { RankBoardView } from "../../components/RankBoardView";
import { Viewer, viewerUrl } from "../../components/Viewer";
import { filledCount, slotLabel } from "../../lib/rankBoard";
import type { ParticipantContext } from "../context";
import { FavoriteBox } from "./FavoriteBox";
import { FAVORITE_ZONE } from "./labels";
import { PredictedBestControl } from "./PredictedBestControl";
import { RankingFooter, useFinishFocus } from "./RankingFooter";
import { useRankingBoard } from "./useRankingBoard";
import { TrialHeader } from "./TrialHeader";

export function RankingBoard({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const query = doc.query as NonNullable<SessionDocument["query"]>;
  const trial = doc.trial as NonNullable<SessionDocument["trial"]>;
  const announce = useAnnounce();
  const ranking = useRankingBoard(doc, ctx);
  const { board, labels, player } = ranking;
  const helpId = `help-${query.id}`;
  const finishButton = useFinishFocus(ranking.confirmFinish, helpId);
  const viewerMedia = viewerUrl(player.item);
  const viewerClip = viewerMedia ? ctx.clips.get(viewerMedia) : undefined;

  return (
    <main
      className="page ranking"
      data-step="ranking"
      data-query-id={query.id}
      data-trial-id={trial.id}
      data-iteration={trial.iteration}
      data-variant={trial.variant}
      aria-busy={ranking.busy !== null}
    >
      <TrialHeader doc={doc} trial={trial} />
      {trial.prompt && (
        <p className="task-prompt" data-testid="task-prompt">
          {trial.prompt}
        </p>
      )}

      <DragBoard
        onDrop={ranking.onDrop}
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
              item={player.item}
              clip={viewerClip}
              loading={player.loading}
              onRetry={(url) => ctx.clips.retry(url)}
              onView={ranking.views.record}
              control={ranking.views.control}
            />
            <aside className="side" aria-label="Favorite and predicted best">
              <FavoriteBox
                favorite={ranking.favorite}
                candidates={query.candidates}
                onPlay={player.playFavorite}
              />
              <PredictedBestControl
                available={trial.can_view_predicted_best}
                disabled={player.loading !== null}
                helpId={helpId}
                onView={() => void player.playPredictedBest()}
              />
            </aside>
          </div>

          <RankBoardView
            board={board}
            items={ranking.items}
            testIds={{ item: "candidate", slot: "rank-slot", itemIdAttr: "data-candidate-id" }}
            onChange={ranking.changeBoard}
            onBlocked={(message) => announce(message, "assertive")}
            onActivate={player.playCandidate}
            onFavorite={ranking.makeFavorite}
            onFilled={ranking.focusSubmit}
            poolTitle="Candidates (click to play)"
            helpId={helpId}
            disabled={ranking.busy !== null}
          />
        </div>
      </DragBoard>

      <RankingFooter
        trial={trial}
        helpId={helpId}
        error={ranking.error}
        busy={ranking.busy}
        complete={ranking.complete}
        canReset={filledCount(board) > 0}
        canSubmit={ranking.canSubmit}
        hint={ranking.hint}
        confirmFinish={ranking.confirmFinish}
        setConfirmFinish={ranking.setConfirmFinish}
        submitButton={ranking.submitButton}
        finishButton={finishButton}
        onReset={ranking.resetBoard}
        onSubmit={() => void ranking.submit(null)}
        onFinish={() => void ranking.finishTrial()}
      />

      <KeysHelp helpId={helpId} slots={board.slots.length} />
    </main>
  );
}

/** How the board works from the keyboard; the boxes are described by it. */
function KeysHelp({ helpId, slots }: { helpId: string; slots: number }) {
  return (
    <p id={helpId} className="keys-help">
      Keyboard: Tab to a box, <kbd>Enter</kbd> plays it, <kbd>1</kbd>–<kbd>{slots}</kbd> give it
      that rank (1 = most preferred), <kbd>0</kbd> takes it out, <kbd>←</kbd> <kbd>→</kbd> shift it,{" "}
      <kbd>F</kbd> makes it your favorite. After a box is placed, the next unranked one has the
      focus.
    </p>
  );
}
