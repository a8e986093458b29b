/**
 * The large clip viewer. It plays whatever the participant last chose
 * (a candidate, the favorite, the predicted best) from the preloaded blob;
 * items without a clip (synthetic domains) are shown by their item number.
 */
import { useEffect, useRef, useState } from "react";
import type { PlayKind } from "../api";
import { type ClipState, describeProgress, progressFraction } from "../lib/clips";

export interface ViewerItem {
  kind: PlayKind;
  /** "Candidate A", "Your favorite", "Predicted best". */
  title: string;
  trajectory_id: number;
  clip_url: string | null;
  /** Increases on every play, so choosing the same item again restarts it. */
  play_count: number;
}

export function syntheticName(trajectoryId: number): string {
  return `Synthetic item #${trajectoryId}`;
}

export function Viewer({
  item,
  clip,
  onRetry,
  loading,
}: {
  item: ViewerItem | null;
  clip: ClipState | undefined;
  onRetry: (url: string) => void;
  /** Set while the item itself is being fetched (the predicted best). */
  loading?: string | null;
}) {
  const video = useRef<HTMLVideoElement>(null);
  const objectUrl = clip?.status === "loaded" ? clip.object_url : null;
  // A file that downloaded but does not decode (a broken render) is an error too.
  const [undecodable, setUndecodable] = useState<string | null>(null);

  useEffect(() => {
    const v = video.current;
    if (!v || !objectUrl) return;
    v.currentTime = 0;
    // Muted clips may autoplay everywhere; the clips have no sound track anyway.
    void v.play().catch(() => undefined);
  }, [objectUrl, item?.play_count]);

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
        ref={video}
        key={objectUrl}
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
