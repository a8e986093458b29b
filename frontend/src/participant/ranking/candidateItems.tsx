/**
 * The candidates as boxes of the ranking board: a box can be ranked once its file has
 * loaded (a live item or one without a stimulus at once), says why not otherwise, wears a
 * star when it is the favorite, and offers to load its file again when that failed.
 */
import type { CandidateOut, FavoriteOut } from "../../api";
import type { BoardItem } from "../../components/RankBoardView";
import { mediaUrlOf } from "../../lib/stimulus";
import type { ParticipantContext } from "../context";
import { CandidateStatus } from "./CandidateStatus";

/** The candidate's file in the clip store (undefined: none, or not asked for yet). */
export function clipOf(ctx: ParticipantContext, c: CandidateOut) {
  const url = mediaUrlOf(c);
  return url ? ctx.clips.get(url) : undefined;
}

/** Whether the candidate can be shown (and ranked): its file has loaded, or it has none. */
export function isReady(ctx: ParticipantContext, c: CandidateOut): boolean {
  const url = mediaUrlOf(c);
  return url === null || ctx.clips.isLoaded(url);
}

export function candidateItems({
  candidates,
  labels,
  favorite,
  unwatched,
  requireFullView,
  noun,
  ctx,
  announce,
}: {
  candidates: readonly CandidateOut[];
  labels: ReadonlyMap<string, string>;
  favorite: FavoriteOut | null;
  /** The candidates still to be watched to the end (when the query asks for it). */
  unwatched: readonly string[];
  requireFullView: boolean;
  /** What the participant does with the query's kind: "clip", "image"… */
  noun: string;
  ctx: ParticipantContext;
  announce: (text: string, urgency?: "polite" | "assertive") => void;
}): Map<string, BoardItem> {
  return new Map<string, BoardItem>(
    candidates.map((c) => {
      const label = labels.get(c.id) as string;
      const state = clipOf(ctx, c);
      const ready = isReady(ctx, c);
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
              watched={requireFullView ? !unwatched.includes(c.id) : null}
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
}
