/**
 * The viewer's viewing records of a query (play, pause, seek, ended, with the fraction
 * watched): the union of what has been watched of each item, kept for the draft and for
 * `require_full_view`, and each record sent in the batch of clip events (in order, resent
 * through outages).
 */
import { type RefObject, useCallback, useRef, useState } from "react";
import type { ViewEventIn } from "../../api";
import type { ViewerControl, ViewReport } from "../../components/Viewer";
import { uuid4 } from "../../lib/draft";
import { type ViewingState, addPlayed, emptyViewing, markEnded, viewKey } from "../../lib/viewing";
import type { ParticipantContext } from "../context";

export interface ViewingRecords {
  viewing: ViewingState;
  /** The viewer's handle, to stop it. */
  control: RefObject<ViewerControl | null>;
  /** Record what the player did (the viewer's `onView`). */
  record: (report: ViewReport) => void;
  /** Stop the player and send its last record; nothing more is recorded while sending. */
  stop: () => void;
  /** Record again (the submit failed: the participant stays on the query). */
  resume: () => void;
}

export function useViewingRecords(
  ctx: ParticipantContext,
  initial: ViewingState | undefined,
): ViewingRecords {
  const control = useRef<ViewerControl>(null);
  // The records so far; a ref as well, since several player events can come between two
  // renders and each needs the union before it.
  const now = useRef<ViewingState>(initial ?? emptyViewing());
  const [viewing, setViewing] = useState<ViewingState>(now.current);
  // Off while a submit is under way: a record sent behind the ranking would land on the next
  // query (the viewer is stopped, and its last record sent, before the ranking goes).
  const recording = useRef(true);

  const record = useCallback(
    (r: ViewReport): void => {
      if (!recording.current) return;
      const { item } = r;
      const key =
        item.kind === "candidate" && item.candidate_id !== null
          ? viewKey("candidate", item.candidate_id)
          : viewKey(item.kind, item.trajectory_id);
      // An image or live drawing on screen is seen whole.
      const added = r.whole
        ? { state: now.current, fraction: 1 }
        : addPlayed(now.current, key, r.played, r.duration_s);
      let next = added.state;
      if (r.kind === "ended" && item.kind === "candidate" && item.candidate_id !== null) {
        next = markEnded(next, item.candidate_id);
      }
      now.current = next;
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

  const stop = useCallback((): void => {
    control.current?.stop();
    recording.current = false;
  }, []);
  const resume = useCallback((): void => {
    recording.current = true;
  }, []);

  return { viewing, control, record, stop, resume };
}
