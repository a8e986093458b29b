/**
 * The large clip viewer. It plays whatever the participant last chose
 * (a candidate, the favorite, the predicted best) from the preloaded blob;
 * items without a clip (synthetic domains) are shown by their item number.
 *
 * It reports what the player does (`onView`): play, pause, seek and ended,
 * each with the position, the duration and what the element has played so
 * far. Seeks the viewer makes itself (restarting a clip, or the browser
 * rewinding an ended clip on play) are not the participant's and are not
 * reported; nor is the pause a browser fires just before `ended`.
 */
import { type Ref, useCallback, useEffect, useImperativeHandle, useRef, useState } from "react";
import type { PlayKind, ViewEventIn } from "../api";
import { type ClipState, describeProgress, progressFraction } from "../lib/clips";
import { type Interval, intervalsOf } from "../lib/viewing";

export interface ViewerItem {
  kind: PlayKind;
  /** "Candidate A", "Your favorite", "Predicted best". */
  title: string;
  /** The candidate shown (kind "candidate"), else null. */
  candidate_id: string | null;
  trajectory_id: number;
  clip_url: string | null;
  /** Increases on every play, so choosing the same item again restarts it. */
  play_count: number;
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
}

export interface ViewerControl {
  /** Pause the clip (reporting the pause now, so it is sent before what follows). */
  stop: () => void;
}

export function syntheticName(trajectoryId: number): string {
  return `Synthetic item #${trajectoryId}`;
}

function durationOf(v: HTMLVideoElement): number | null {
  return Number.isFinite(v.duration) && v.duration > 0 ? v.duration : null;
}

export function Viewer({
  item,
  clip,
  onRetry,
  loading,
  onView,
  control,
}: {
  item: ViewerItem | null;
  clip: ClipState | undefined;
  onRetry: (url: string) => void;
  /** Set while the item itself is being fetched (the predicted best). */
  loading?: string | null;
  onView?: (report: ViewReport) => void;
  control?: Ref<ViewerControl>;
}) {
  const video = useRef<HTMLVideoElement | null>(null);
  const objectUrl = clip?.status === "loaded" ? clip.object_url : null;
  // A file that downloaded but does not decode (a broken render) is an error too.
  const [undecodable, setUndecodable] = useState<string | null>(null);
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
    (kind: ViewReport["kind"], v: HTMLVideoElement, of: ViewerItem | null): void => {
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
    (v: HTMLVideoElement | null) => {
      video.current = v;
      if (!v) return;
      // iOS Safari before 10 knows only the prefixed attribute (playsInline sets the other).
      v.setAttribute("webkit-playsinline", "");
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
    // no sound track anyway. Where autoplay is refused (iOS Low Power Mode), the controls'
    // play button works.
    void v.play().catch(() => undefined);
  }, [objectUrl, item?.play_count]);

  /** Events of this element only (a replaced one may still fire as it goes). */
  const mine = (e: { currentTarget: HTMLVideoElement }): HTMLVideoElement | null =>
    e.currentTarget === video.current ? e.currentTarget : null;

  const caption = item ? (
    <p className="viewer-caption" data-testid="viewer-caption">
      <strong>{item.title}</strong>
      {item.clip_url === null && <> — {syntheticName(item.trajectory_id)}</>}
    </p>
  ) : (
    <p className="viewer-caption" data-testid="viewer-caption">
      Click a box to play its clip here.
    </p>
  );

  let body;
  if (loading) {
    body = (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="loading" aria-busy="true">
        {loading}
      </div>
    );
  } else if (!item) {
    body = (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="none">
        Nothing playing yet
      </div>
    );
  } else if (item.clip_url === null) {
    body = (
      <div
        className="viewer-placeholder synthetic"
        data-testid="viewer"
        data-kind={item.kind}
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
        role="img"
        aria-label={`${item.title}: ${syntheticName(item.trajectory_id)} (this item has no video clip)`}
      >
        <span className="synthetic-id">{syntheticName(item.trajectory_id)}</span>
        <span className="synthetic-note">
          This study domain is synthetic: its items have no video.
        </span>
      </div>
    );
  } else if (objectUrl && undecodable === objectUrl) {
    body = (
      <div
        className="viewer-placeholder error"
        data-testid="viewer"
        data-kind={item.kind}
        role="alert"
      >
        <span>This clip downloaded but cannot be played by this browser.</span>
      </div>
    );
  } else if (objectUrl) {
    body = (
      <video
        ref={attach}
        key={`${item.kind}:${item.candidate_id ?? item.trajectory_id}:${objectUrl}`}
        className="viewer-video"
        data-testid="viewer"
        data-kind={item.kind}
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
        src={objectUrl}
        muted
        playsInline
        controls
        preload="auto"
        aria-label={`${item.title} clip`}
        onError={() => {
          console.error(`PrefLab: the clip ${item.clip_url} cannot be decoded`);
          setUndecodable(objectUrl);
        }}
        onPlay={(e) => {
          const v = mine(e);
          if (!v) return;
          playing.current = true;
          emit("play", v, item);
        }}
        onPause={(e) => {
          const v = mine(e);
          // The pause a browser fires at the end comes with `ended`, reported as such.
          if (!v || v.ended || !playing.current) return;
          playing.current = false;
          emit("pause", v, item);
        }}
        onSeeked={(e) => {
          const v = mine(e);
          if (!v) return;
          const rewound = atEnd.current && v.currentTime < 0.05;
          atEnd.current = false;
          if (ownSeeks.current > 0) {
            ownSeeks.current -= 1;
            return;
          }
          // Play pressed on an ended clip: the browser rewinds it before playing.
          if (!rewound) emit("seek", v, item);
        }}
        onEnded={(e) => {
          const v = mine(e);
          if (!v) return;
          playing.current = false;
          atEnd.current = true;
          emit("ended", v, item);
        }}
      />
    );
  } else if (clip?.status === "error") {
    body = (
      <div
        className="viewer-placeholder error"
        data-testid="viewer"
        data-kind={item.kind}
        role="alert"
      >
        <span>The clip could not be loaded: {clip.message}.</span>
        <button type="button" onClick={() => item.clip_url && onRetry(item.clip_url)}>
          Try again
        </button>
      </div>
    );
  } else {
    const fraction = progressFraction(clip);
    body = (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="loading" aria-busy="true">
        <span>{describeProgress(clip)}</span>
        <progress max={1} value={fraction ?? undefined} aria-label="Clip loading progress" />
      </div>
    );
  }

  return (
    <section className="viewer" aria-label="Clip viewer">
      {caption}
      {body}
    </section>
  );
}
