/** What the viewer is given to show, and what it reports of the player. */
import type { PlayKind, StimulusOut, ViewEventIn } from "../../api";
import { mediaUrlOf } from "../../lib/stimulus";
import type { Interval } from "../../lib/viewing";

export interface ViewerItem {
  kind: PlayKind;
  /** "Candidate A", "Your favorite", "Predicted best". */
  title: string;
  /** The candidate shown (kind "candidate"), else null. */
  candidate_id: string | null;
  trajectory_id: number;
  /** What is shown for it (null: the domain has no stimuli). */
  stimulus: StimulusOut | null;
  /** Increases on every play, so choosing the same item again restarts it. */
  play_count: number;
}

/** The file the viewer plays or shows for the item (null for live items and none). */
export function viewerUrl(item: ViewerItem | null): string | null {
  return item ? mediaUrlOf({ clip_url: null, stimulus: item.stimulus }) : null;
}

/** One thing the player did, with what the element had played of the item by then. */
export interface ViewReport {
  item: ViewerItem;
  kind: ViewEventIn["kind"];
  position_s: number;
  duration_s: number | null;
  played: Interval[];
  /** performance.now() when it happened. */
  client_time_ms: number;
  /** An image or live drawing on screen: seen in full. */
  whole?: boolean;
}

export interface ViewerControl {
  /** Pause the clip (reporting the pause now, so it is sent before what follows). */
  stop: () => void;
}

export function syntheticName(trajectoryId: number): string {
  return `Synthetic item #${trajectoryId}`;
}
