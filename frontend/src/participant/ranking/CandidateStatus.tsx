/** What a candidate's box says under its label: loading, ready, watched, or why it failed. */
import type { CandidateOut } from "../../api";
import { syntheticName } from "../../components/Viewer";
import { describeProgress, progressFraction } from "../../lib/clips";
import { isTimed, mediaUrlOf, stimulusOf } from "../../lib/stimulus";
import type { ParticipantContext } from "../context";

export function CandidateStatus({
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
