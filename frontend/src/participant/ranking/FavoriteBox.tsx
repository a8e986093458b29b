/**
 * The Favorite box: a drop zone that keeps one item for the whole trial, said to be the same
 * as one of the candidates or from an earlier query, and played again from here.
 */
import type { CandidateOut, FavoriteOut } from "../../api";
import { DropZone } from "../../components/dnd";
import { syntheticName } from "../../components/Viewer";
import { stimulusOf } from "../../lib/stimulus";
import { FAVORITE_ZONE, candidateLabel } from "./labels";

export function FavoriteBox({
  favorite,
  candidates,
  onPlay,
}: {
  favorite: FavoriteOut | null;
  candidates: readonly CandidateOut[];
  onPlay: () => void;
}) {
  const match = favorite
    ? candidates.findIndex((c) => c.trajectory_id === favorite.trajectory_id)
    : -1;
  return (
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
            {match >= 0 ? `Same as ${candidateLabel(match)}` : "From an earlier query"}
            {stimulusOf(favorite) === null && <> · {syntheticName(favorite.trajectory_id)}</>}
          </span>
          <button type="button" data-testid="play-favorite" onClick={onPlay}>
            ▶ Play favorite
          </button>
        </div>
      ) : (
        <p className="favorite-empty">
          Drag a box here, or press its ☆, to keep it for the whole trial.
        </p>
      )}
    </DropZone>
  );
}
