/**
 * What the viewer shows for its item, by the item's stimulus kind: a placeholder while
 * there is nothing (yet) to show or it failed, the item number of a synthetic item, a live
 * drawing, an image, an audio recording with its own progress bar, or a video.
 */
import type { ReactNode } from "react";
import { type ClipState, describeProgress, progressFraction } from "../../lib/clips";
import { nounOf } from "../../lib/stimulus";
import { liveRenderer } from "../live";
import { type ViewerItem, syntheticName, viewerUrl } from "./items";
import type { MediaEvents } from "./usePlayerReports";

/** The media element's wiring (usePlayerReports). */
export interface Media {
  attach: (v: HTMLMediaElement | null) => (() => void) | undefined;
  events: MediaEvents;
}

/** The audio element's position, of how long (null: not known yet). */
export interface AudioAt {
  at: number;
  duration: number | null;
}

export function ViewerBody({
  item,
  clip,
  objectUrl,
  loading,
  undecodable,
  onRetry,
  live,
  image,
  audio,
  media,
}: {
  item: ViewerItem | null;
  clip: ClipState | undefined;
  objectUrl: string | null;
  loading: string | null | undefined;
  /** The loaded file that does not decode, if it is one. */
  undecodable: string | null;
  onRetry: (url: string) => void;
  live: {
    showId: string;
    error: string | null;
    onShown: (id: string) => void;
    onError: (message: string | null) => void;
  };
  image: { shown: string | null; onLoad: (url: string) => void; onError: (url: string) => void };
  audio: { at: AudioAt; onTime: (e: { currentTarget: HTMLMediaElement }) => void };
  media: Media;
}): ReactNode {
  const kind = item?.stimulus?.kind;
  if (loading) {
    return (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="loading" aria-busy="true">
        {loading}
      </div>
    );
  }
  if (!item) {
    return (
      <div className="viewer-placeholder" data-testid="viewer" data-kind="none">
        Nothing playing yet
      </div>
    );
  }
  if (item.stimulus === null) {
    return (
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
  }
  if (item.stimulus.kind === "live") return <LiveStage item={item} {...live} />;
  if (objectUrl && undecodable === objectUrl) {
    return (
      <div
        className="viewer-placeholder error"
        data-testid="viewer"
        data-kind={item.kind}
        role="alert"
      >
        <span>This {nounOf(kind)} downloaded but cannot be played by this browser.</span>
      </div>
    );
  }
  if (objectUrl && kind === "image") {
    return (
      <div
        className="viewer-image"
        data-testid="viewer"
        data-kind={item.kind}
        data-stimulus="image"
        data-trajectory-id={item.trajectory_id}
        data-play-count={item.play_count}
        data-shown={image.shown === objectUrl ? "true" : "false"}
      >
        <img
          src={objectUrl}
          alt={`${item.title}`}
          onLoad={() => image.onLoad(objectUrl)}
          onError={() => image.onError(objectUrl)}
        />
      </div>
    );
  }
  if (objectUrl && kind === "audio") {
    return <AudioStage item={item} objectUrl={objectUrl} media={media} {...audio} />;
  }
  if (objectUrl) {
    return (
      <video
        ref={media.attach}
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
        {...media.events(item)}
      />
    );
  }
  if (clip?.status === "error") {
    return (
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
  }
  const fraction = progressFraction(clip);
  return (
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

/** A live item, drawn by its renderer module (or why it cannot be). */
function LiveStage({
  item,
  showId,
  error,
  onShown,
  onError,
}: {
  item: ViewerItem;
  showId: string;
  error: string | null;
  onShown: (id: string) => void;
  onError: (message: string | null) => void;
}) {
  const stimulus = item.stimulus as NonNullable<ViewerItem["stimulus"]>;
  const Renderer = liveRenderer(stimulus.renderer);
  if (!Renderer || error) {
    return (
      <div
        className="viewer-placeholder error"
        data-testid="viewer"
        data-kind={item.kind}
        role="alert"
      >
        <span>
          {error ??
            `This study draws its items with the renderer "${stimulus.renderer ?? ""}", which this version of PrefLab does not have.`}
        </span>
      </div>
    );
  }
  return (
    <div
      className="viewer-live"
      data-testid="viewer"
      data-kind={item.kind}
      data-stimulus="live"
      data-renderer={stimulus.renderer ?? ""}
      data-trajectory-id={item.trajectory_id}
      data-play-count={item.play_count}
    >
      <Renderer
        stimulus={stimulus}
        title={item.title}
        showId={showId}
        onShown={onShown}
        onError={onError}
      />
    </div>
  );
}

/** A recording, with the browser's controls and a progress bar of its own. */
function AudioStage({
  item,
  objectUrl,
  media,
  at,
  onTime,
}: {
  item: ViewerItem;
  objectUrl: string;
  media: Media;
  at: AudioAt;
  onTime: (e: { currentTarget: HTMLMediaElement }) => void;
}) {
  const fraction = at.duration !== null ? Math.min(1, at.at / at.duration) : 0;
  return (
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
        ref={media.attach}
        key={`${item.kind}:${item.candidate_id ?? item.trajectory_id}:${objectUrl}`}
        className="viewer-audio-player"
        src={objectUrl}
        controls
        preload="auto"
        aria-label={`${item.title} recording`}
        onTimeUpdate={onTime}
        onLoadedMetadata={onTime}
        onDurationChange={onTime}
        {...media.events(item)}
      />
      <div className="audio-progress">
        <progress
          max={1}
          value={fraction}
          data-testid="audio-progress"
          aria-label={`${item.title}: played ${Math.round(fraction * 100)}%`}
        />
        <span className="audio-time" aria-hidden="true">
          {clock(at.at)} / {clock(at.duration)}
        </span>
      </div>
    </div>
  );
}

/** A position in a recording: "0.6 s" under a minute (short recordings), else "1:05". */
function clock(seconds: number | null): string {
  if (seconds === null || !Number.isFinite(seconds)) return "–";
  if (seconds < 60) return `${Math.max(0, seconds).toFixed(1)} s`;
  const s = Math.floor(seconds);
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
}
