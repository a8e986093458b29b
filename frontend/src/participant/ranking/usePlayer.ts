/**
 * What the large viewer shows on the ranking screen, and the plays: a candidate, the
 * favorite, or the predicted best (asked of the server first). Every play shows its item
 * from the start, even if it is there already, is logged (held with the viewing records,
 * sent together) and is announced.
 */
import { useRef, useState } from "react";
import type { CandidateOut, FavoriteOut, PlayEvent } from "../../api";
import { useAnnounce } from "../../components/LiveRegion";
import { type ViewerItem, syntheticName } from "../../components/Viewer";
import { describeProgress } from "../../lib/clips";
import { uuid4 } from "../../lib/draft";
import { mediaUrlOf, stimulusOf, verbOf } from "../../lib/stimulus";
import { type ParticipantContext, describeError } from "../context";
import { clipOf } from "./candidateItems";

export interface Player {
  /** What the viewer shows (null: nothing yet). */
  item: ViewerItem | null;
  /** Set while the item itself is being fetched (the predicted best). */
  loading: string | null;
  playCandidate: (candidateId: string) => void;
  playFavorite: () => void;
  playPredictedBest: () => Promise<void>;
}

export function usePlayer({
  ctx,
  byId,
  labels,
  favorite,
  onPlay,
  onCandidatePlayed,
  setError,
}: {
  ctx: ParticipantContext;
  byId: ReadonlyMap<string, CandidateOut>;
  labels: ReadonlyMap<string, string>;
  favorite: FavoriteOut | null;
  /** Any play, as it starts (the query's clock notes the first). */
  onPlay: () => void;
  /** A candidate's play, to count it. */
  onCandidatePlayed: (candidateId: string) => void;
  setError: (message: string) => void;
}): Player {
  const announce = useAnnounce();
  const [item, setItem] = useState<ViewerItem | null>(null);
  const [loading, setLoading] = useState<string | null>(null);
  const serial = useRef(0);

  const play = (
    shown: Omit<ViewerItem, "play_count">,
    event: PlayEvent,
    announcement: string,
  ): void => {
    serial.current += 1;
    onPlay();
    setLoading(null);
    setItem({ ...shown, play_count: serial.current });
    ctx.events.add({ play: { ...event, client_event_id: uuid4() } });
    announce(announcement);
  };

  const playCandidate = (candidateId: string): void => {
    const c = byId.get(candidateId);
    if (!c) return;
    const label = labels.get(candidateId) as string;
    const state = clipOf(ctx, c);
    const stimulus = stimulusOf(c);
    onCandidatePlayed(candidateId);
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
    setLoading("Asking for the predicted best…");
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
      setLoading(null);
    }
  };

  return { item, loading, playCandidate, playFavorite, playPredictedBest };
}
