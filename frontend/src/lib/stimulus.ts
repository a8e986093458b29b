/**
 * What an item shows the participant: its stimulus, one of four kinds.
 *
 * - `video`, `image`, `audio`: a media file behind a signed link, preloaded
 *   whole into the clip store (lib/clips.ts) before the item can be ranked;
 * - `live`: drawn in the browser from the item's parameters by the front-end
 *   renderer module its `renderer` names (components/live/), with nothing to
 *   download but the renderer itself.
 *
 * Videos and audio are "watched to the end" when they play to their end (the
 * protocol's `require_full_view`); an image or a live drawing counts as viewed
 * as soon as it is shown. Items of a domain without stimuli (the synthetic
 * ones) have none and are shown by their item number.
 */

import type { CandidateOut, StimulusKind, StimulusOut } from "../api";

/**
 * Anything of the session document that shows an item (candidate, favorite, predicted
 * best); an older server sends its `clip_url` only.
 */
export type Shown = Pick<CandidateOut, "clip_url"> & Partial<Pick<CandidateOut, "stimulus">>;

/** The item's stimulus; a bare `clip_url` (an older server) is a video. */
export function stimulusOf(item: Shown | null | undefined): StimulusOut | null {
  if (!item) return null;
  if (item.stimulus) return item.stimulus;
  return item.clip_url
    ? {
        kind: "video",
        url: item.clip_url,
        mime_type: "video/mp4",
        renderer: null,
        parameters: null,
        parameter_names: null,
        renderer_options: null,
      }
    : null;
}

/** The file to preload for the item, or null (live drawings and items without a stimulus). */
export function mediaUrlOf(item: Shown | null | undefined): string | null {
  const s = stimulusOf(item);
  return s && s.kind !== "live" ? s.url : null;
}

/** Whether the item has something that plays over time, which can be watched to its end. */
export function isTimed(kind: StimulusKind | undefined): boolean {
  return kind === "video" || kind === "audio";
}

/** What the participant does with a kind, for labels: "clip", "image", "recording", "face". */
export function nounOf(kind: StimulusKind | undefined): string {
  switch (kind) {
    case "image":
      return "image";
    case "audio":
      return "recording";
    case "live":
      return "drawing";
    default:
      return "clip";
  }
}

/** The verb of playing it: "Playing", "Showing". */
export function verbOf(kind: StimulusKind | undefined): string {
  return isTimed(kind) ? "Playing" : "Showing";
}
