/**
 * The large viewer. It shows whatever the participant last chose (a
 * candidate, the favorite, the predicted best), by its stimulus kind: a video
 * or an audio recording plays from the preloaded blob (audio with a visible
 * player and progress bar), an image is shown from it, a live item is drawn
 * by its renderer module; items without a stimulus (synthetic domains) are
 * shown by their item number.
 *
 * It reports what the player does (`onView`): play, pause, seek and ended,
 * each with the position, the duration and what the element has played so
 * far. Seeks the viewer makes itself (restarting a clip, or the browser
 * rewinding an ended clip on play) are not the participant's and are not
 * reported; nor is the pause a browser fires just before `ended`. An image
 * or a live drawing is reported as played and ended (`whole`) once it is on
 * screen: it is seen in full when shown.
 */
import { type Ref, useCallback, useEffect, useImperativeHandle, useRef, useState } from "react";
import type { PlayKind, ViewEventIn } from "../api";
import { type ClipState, describeProgress, progressFraction } from "../lib/clips";
import { type Stimulus, mediaUrlOf, nounOf } from "../lib/stimulus";
import { type Interval, intervalsOf } from "../lib/viewing";
import { liveRenderer } from "./live";

export interface ViewerItem {
  kind: PlayKind;
  /** "Candidate A", "Your favorite", "Predicted best". */
  title: string;
  /** The candidate shown (kind "candidate"), else null. */
  candidate_id: string | null;
  trajectory_id: number;
  /** What is shown for it (null: the domain has no stimuli). */
  stimulus: Stimulus | null;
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

function durationOf(v: HTMLMediaElement): number | null {
  return Number.isFinite(v.duration) && v.duration > 0 ? v.duration : null;
}

/** A position in a recording: "0.6 s" under a minute (short recordings), else "1:05". */
function clock(seconds: number | null): string {
  if (seconds === null || !Number.isFinite(seconds)) return "–";
  if (seconds < 60) return `${Math.max(0, seconds).toFixed(1)} s`;
  const s = Math.floor(seconds);
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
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
  const video = useRef<HTMLMediaElement | null>(null);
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

  /** Events of this element only (a replaced one may still fire as it goes). */
  const mine = (e: { currentTarget: HTMLMediaElement }): HTMLMediaElement | null =>
    e.currentTarget === video.current ? e.currentTarget : null;

  // An image or live drawing is seen whole once on screen: played and ended at once, on
  // every show (choosing it again shows it again).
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
  const [imageShown, setImageShown] = useState<string | null>(null);
  const [liveError, setLiveError] = useState<string | null>(null);
  const kind = item?.stimulus?.kind;
  const showKey = item
    ? `${item.kind}:${item.candidate_id ?? item.trajectory_id}:${item.play_count}`
    : "";
  // Once per show (the item's play count is in showKey), once its image has loaded.
  const imageReady = kind === "image" && objectUrl !== null && imageShown === objectUrl;
  useEffect(() => {
    if (imageReady && shown.current) showWhole(shown.current);
  }, [showKey, imageReady, showWhole]);
  useEffect(() => setLiveError(null), [item?.stimulus]);
  const onLiveShown = useCallback(
    (id: string): void => {
      if (shown.current && id === showKey) showWhole(shown.current);
    },
    [showKey, showWhole],
  );
  // Audio's own progress bar (besides the browser's controls): where it is, of how long.
  const [audioAt, setAudioAt] = useState<{ at: number; duration: number | null }>({
    at: 0,
    duration: null,
  });
  const onTime = (e: { currentTarget: HTMLMediaElement }): void => {
    const v = mine(e);
    if (v) setAudioAt({ at: v.currentTime, duration: durationOf(v) });
  };

  const caption = item ? (
    <p className="viewer-caption" data-testid="viewer-caption">
      <strong>{item.title}</strong>
      {item.stimulus === null && <> — {syntheticName(item.trajectory_id)}</>}
    </p>
  ) : (
    <p className="viewer-caption" data-testid="viewer-caption">
      Click a box to play or show it here.
    </p>
  );

  // The handlers every media element reports through (video and audio alike).
  const mediaEvents = (of: ViewerItem) => ({
    onPlay: (e: { currentTarget: HTMLMediaElement }) => {
      const v = mine(e);
      if (!v) return;
      playing.current = true;
      emit("play", v, of);
    },
    onPause: (e: { currentTarget: HTMLMediaElement }) => {
      const v = mine(e);
      // The pause a browser fires at the end comes with `ended`, reported as such.
      if (!v || v.ended || !playing.current) return;
      playing.current = false;
      emit("pause", v, of);
    },
    onSeeked: (e: { currentTarget: HTMLMediaElement }) => {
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
    onEnded: (e: { currentTarget: HTMLMediaElement }) => {
      const v = mine(e);
      if (!v) return;
      playing.current = false;
      atEnd.current = true;
      emit("ended", v, of);
    },
    onError: () => {
      console.error(`PrefLab: the ${nounOf(kind)} ${viewerUrl(of)} cannot be decoded`);
      setUndecodable(objectUrl);
    },
  });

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
  } else if (item.stimulus === null) {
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
  } else if (item.stimulus.kind === "live") {
    const Renderer = liveRenderer(item.stimulus.renderer);
    body =
      Renderer && !liveError ? (
        <div
          className="viewer-live"
          data-testid="viewer"
          data-kind={item.kind}
          data-stimulus="live"
          data-renderer={item.stimulus.renderer ?? ""}
          data-trajectory-id={item.trajectory_id}
          data-play-count={item.play_count}
        >
          <Renderer
            stimulus={item.stimulus}
            title={item.title}
            showId={showKey}
            onShown={onLiveShown}
            onError={setLiveError}
          />
        </div>
      ) : (
        <div
          className="viewer-placeholder error"
          data-testid="viewer"
          data-kind={item.kind}
          role="alert"
        >
          <span>
            {liveError ??
              `This study draws its items with the renderer "${item.stimulus.renderer ?? ""}", which this version of PrefLab does not have.`}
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
        <span>This {nounOf(kind)} downloaded but cannot be played by this browser.</span>
      </div>
    );
  } else if (objectUrl && kind === "image") {
    body = (
      <div
        className="viewer-image"
        data-testid="viewer"
        data-kind={item.kind}
        data-stimulus="image"
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
        data-shown={imageShown === objectUrl ? "true" : "false"}
      >
        <img
          src={objectUrl}
          alt={`${item.title}`}
          onLoad={() => setImageShown(objectUrl)}
          onError={() => setUndecodable(objectUrl)}
        />
      </div>
    );
  } else if (objectUrl && kind === "audio") {
    const fraction = audioAt.duration !== null ? Math.min(1, audioAt.at / audioAt.duration) : 0;
    body = (
      <div
        className="viewer-audio"
        data-testid="viewer"
        data-kind={item.kind}
        data-stimulus="audio"
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
      >
        <span className="audio-glyph" aria-hidden="true">
          ♪
        </span>
        <audio
          ref={attach}
          key={`${item.kind}:${item.candidate_id ?? item.trajectory_id}:${objectUrl}`}
          className="viewer-audio-player"
          src={objectUrl}
          controls
          preload="auto"
          aria-label={`${item.title} recording`}
          onTimeUpdate={onTime}
          onLoadedMetadata={onTime}
          onDurationChange={onTime}
          {...mediaEvents(item)}
        />
        <div className="audio-progress">
          <progress
            max={1}
            value={fraction}
            data-testid="audio-progress"
            aria-label={`${item.title}: played ${Math.round(fraction * 100)}%`}
          />
          <span className="audio-time" aria-hidden="true">
            {clock(audioAt.at)} / {clock(audioAt.duration)}
          </span>
        </div>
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
        data-stimulus="video"
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
        src={objectUrl}
        muted
        playsInline
        controls
        preload="auto"
        aria-label={`${item.title} clip`}
        {...mediaEvents(item)}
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
        <span>
          The {nounOf(kind)} could not be loaded: {clip.message}.
        </span>
        <button
          type="button"
          onClick={() => {
            const url = viewerUrl(item);
            if (url) onRetry(url);
          }}
        >
          Try again
        </button>
      </div>
    );
  } else {
    const fraction = progressFraction(clip);
    body = (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="loading" aria-busy="true">
        <span>{describeProgress(clip)}</span>
        <progress
          max={1}
          value={fraction ?? undefined}
          aria-label={`${nounOf(kind)} loading progress`}
        />
      </div>
    );
  }

  return (
    <section className="viewer" aria-label="Viewer">
      {caption}
      {body}
    </section>
  );
}
