/**
 * What the viewer's media element does, as reports (`onView`): play, pause, seek and ended,
 * each with the position, the duration and what the element has played so far. Seeks the
 * viewer makes itself (restarting a clip, or the browser rewinding an ended clip on play)
 * are not the participant's and are not reported; nor is the pause a browser fires just
 * before `ended`. An item that is seen whole (an image, a live drawing) is reported as
 * played and ended at once (`showWhole`).
 */
import {
  type Ref,
  type RefObject,
  useCallback,
  useEffect,
  useImperativeHandle,
  useRef,
} from "react";
import { intervalsOf } from "../../lib/viewing";
import type { ViewReport, ViewerControl, ViewerItem } from "./items";

type MediaEvent = { currentTarget: HTMLMediaElement };

/** The handlers every media element reports through (video and audio alike). */
export type MediaEvents = (of: ViewerItem) => {
  onPlay: (e: MediaEvent) => void;
  onPause: (e: MediaEvent) => void;
  onSeeked: (e: MediaEvent) => void;
  onEnded: (e: MediaEvent) => void;
  onError: () => void;
};

export function durationOf(v: HTMLMediaElement): number | null {
  return Number.isFinite(v.duration) && v.duration > 0 ? v.duration : null;
}

export function usePlayerReports({
  item,
  objectUrl,
  onView,
  control,
  onUndecodable,
}: {
  item: ViewerItem | null;
  /** The item's file, once loaded (null: none, or not yet). */
  objectUrl: string | null;
  onView: ((report: ViewReport) => void) | undefined;
  control: Ref<ViewerControl> | undefined;
  /** The element cannot decode the item's file (a broken render). */
  onUndecodable: (of: ViewerItem) => void;
}): {
  /** The ref of the item's media element. */
  attach: (v: HTMLMediaElement | null) => (() => void) | undefined;
  mediaEvents: MediaEvents;
  /** The element of an event, if it is still the current one (a replaced one may still fire). */
  mine: (e: MediaEvent) => HTMLMediaElement | null;
  /** Report an item seen whole: played and ended at once. */
  showWhole: (of: ViewerItem) => void;
  /** The item shown, as of the last render. */
  shown: RefObject<ViewerItem | null>;
} {
  const video = useRef<HTMLMediaElement | null>(null);
  // What the current element is doing, as its events have told (read when it goes away).
  const playing = useRef(false);
  // Seeks to come that the viewer makes, not the participant.
  const ownSeeks = useRef(0);
  // Set at `ended`: playing again from the end rewinds first, a seek the browser makes.
  const atEnd = useRef(false);
  const shown = useRef(item);
  shown.current = item;
  const report = useRef(onView);
  report.current = onView;

  const emit = useCallback(
    (kind: ViewReport["kind"], v: HTMLMediaElement, of: ViewerItem | null): void => {
      if (!of || !report.current) return;
      report.current({
        item: of,
        kind,
        position_s: v.currentTime,
        duration_s: durationOf(v),
        played: intervalsOf(v.played),
        client_time_ms: performance.now(),
      });
    },
    [],
  );

  useImperativeHandle(
    control,
    () => ({
      stop: () => {
        const v = video.current;
        if (!v || !playing.current) return;
        playing.current = false;
        emit("pause", v, shown.current);
        v.pause();
      },
    }),
    [emit],
  );

  // The element of one item: when it goes away (another item, or the screen) while playing,
  // that is where the participant stopped watching it.
  const attach = useCallback(
    (v: HTMLMediaElement | null) => {
      video.current = v;
      if (!v) return;
      // iOS Safari before 10 knows only the prefixed attribute (playsInline sets the other).
      if (v instanceof HTMLVideoElement) v.setAttribute("webkit-playsinline", "");
      // The element is keyed by its item: it shows this one until it goes.
      const of = shown.current;
      playing.current = false;
      ownSeeks.current = 0;
      atEnd.current = false;
      return () => {
        if (playing.current) emit("pause", v, of);
        playing.current = false;
        if (video.current === v) video.current = null;
      };
    },
    [emit],
  );

  useEffect(() => {
    const v = video.current;
    if (!v || !objectUrl) return;
    if (v.currentTime !== 0) {
      ownSeeks.current += 1;
      atEnd.current = false;
      v.currentTime = 0;
    }
    // Muted clips may autoplay everywhere (iOS Safari too, with playsinline); the clips have
    // no sound track anyway. Audio plays with its sound, started by the participant's own
    // click or key press, which browsers allow. Where autoplay is refused (iOS Low Power
    // Mode), the controls' play button works.
    void v.play().catch(() => undefined);
  }, [objectUrl, item?.play_count]);

  const mine = (e: MediaEvent): HTMLMediaElement | null =>
    e.currentTarget === video.current ? e.currentTarget : null;

  // On every show (choosing it again shows it again).
  const showWhole = useCallback((of: ViewerItem): void => {
    if (!report.current) return;
    const at = performance.now();
    for (const kind of ["play", "ended"] as const) {
      report.current({
        item: of,
        kind,
        position_s: 0,
        duration_s: null,
        played: [],
        client_time_ms: at,
        whole: true,
      });
    }
  }, []);

  const mediaEvents: MediaEvents = (of) => ({
    onPlay: (e) => {
      const v = mine(e);
      if (!v) return;
      playing.current = true;
      emit("play", v, of);
    },
    onPause: (e) => {
      const v = mine(e);
      // The pause a browser fires at the end comes with `ended`, reported as such.
      if (!v || v.ended || !playing.current) return;
      playing.current = false;
      emit("pause", v, of);
    },
    onSeeked: (e) => {
      const v = mine(e);
      if (!v) return;
      const rewound = atEnd.current && v.currentTime < 0.05;
      atEnd.current = false;
      if (ownSeeks.current > 0) {
        ownSeeks.current -= 1;
        return;
      }
      // Play pressed on an ended clip: the browser rewinds it before playing.
      if (!rewound) emit("seek", v, of);
    },
    onEnded: (e) => {
      const v = mine(e);
      if (!v) return;
      playing.current = false;
      atEnd.current = true;
      emit("ended", v, of);
    },
    onError: () => onUndecodable(of),
  });

  return { attach, mediaEvents, mine, showWhole, shown };
}
