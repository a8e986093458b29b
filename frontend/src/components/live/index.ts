/**
 * Live renderers: front-end modules that draw an item from its parameters, chosen by the
 * name a domain gives (`stimulus.renderer`). A renderer draws the item it is given, says
 * once it is on screen (`onShown`, with the show's id), and keeps itself out of the
 * keyboard's way (the candidate boxes keep the focus).
 */
import type { ComponentType } from "react";
import type { StimulusOut } from "../../api";
import { PylipsFace } from "./PylipsFace";

export interface LiveRendererProps {
  stimulus: StimulusOut;
  /** The accessible name of what is drawn, e.g. "Candidate A". */
  title: string;
  /** Changes on every show of an item (a replay of the same item too). */
  showId: string;
  /** The item of `showId` is on screen. */
  onShown: (showId: string) => void;
  /** It cannot be drawn: why, in a sentence. */
  onError: (message: string) => void;
}

export const LIVE_RENDERERS: Readonly<Record<string, ComponentType<LiveRendererProps>>> = {
  "pylips-face": PylipsFace,
};

export function liveRenderer(name: string | null | undefined) {
  return name ? LIVE_RENDERERS[name] : undefined;
}
