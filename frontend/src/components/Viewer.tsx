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
 *
 * The parts are in viewer/: the items and reports (items.ts), the player's reports
 * (usePlayerReports), and what is shown for each kind (ViewerBody).
 */
import { type Ref, useCallback, useEffect, useState } from "react";
import type { ClipState } from "../lib/clips";
import { nounOf } from "../lib/stimulus";
import {
  type ViewReport,
  type ViewerControl,
  type ViewerItem,
  syntheticName,
  viewerUrl,
} from "./viewer/items";
import { type AudioAt, ViewerBody } from "./viewer/ViewerBody";
import { durationOf, usePlayerReports } from "./viewer/usePlayerReports";

export { syntheticName, viewerUrl };
export type { ViewReport, ViewerControl, ViewerItem };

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
  const objectUrl = clip?.status === "loaded" ? clip.object_url : null;
  // A file that downloaded but does not decode (a broken render) is an error too.
  const [undecodable, setUndecodable] = useState<string | null>(null);
  const kind = item?.stimulus?.kind;
  const { attach, mediaEvents, mine, showWhole, shown } = usePlayerReports({
    item,
    objectUrl,
    onView,
    control,
    onUndecodable: (of) => {
      console.error(`PrefLab: the ${nounOf(kind)} ${viewerUrl(of)} cannot be decoded`);
      setUndecodable(objectUrl);
    },
  });

  // An image or live drawing is seen whole once on screen: played and ended at once, on
  // every show (choosing it again shows it again).
  const [imageShown, setImageShown] = useState<string | null>(null);
  const [liveError, setLiveError] = useState<string | null>(null);
  const showKey = item
    ? `${item.kind}:${item.candidate_id ?? item.trajectory_id}:${item.play_count}`
    : "";
  // Once per show (the item's play count is in showKey), once its image has loaded.
  const imageReady = kind === "image" && objectUrl !== null && imageShown === objectUrl;
  useEffect(() => {
    if (imageReady && shown.current) showWhole(shown.current);
  }, [showKey, imageReady, showWhole, shown]);
  useEffect(() => setLiveError(null), [item?.stimulus]);
  const onLiveShown = useCallback(
    (id: string): void => {
      if (shown.current && id === showKey) showWhole(shown.current);
    },
    [showKey, showWhole, shown],
  );
  // Audio's own progress bar (besides the browser's controls): where it is, of how long.
  const [audioAt, setAudioAt] = useState<AudioAt>({ at: 0, duration: null });
  const onTime = (e: { currentTarget: HTMLMediaElement }): void => {
    const v = mine(e);
    if (v) setAudioAt({ at: v.currentTime, duration: durationOf(v) });
  };

  return (
    <section className="viewer" aria-label="Viewer">
      <ViewerCaption item={item} />
      <ViewerBody
        item={item}
        clip={clip}
        objectUrl={objectUrl}
        loading={loading}
        undecodable={undecodable}
        onRetry={onRetry}
        live={{ showId: showKey, error: liveError, onShown: onLiveShown, onError: setLiveError }}
        image={{ shown: imageShown, onLoad: setImageShown, onError: setUndecodable }}
        audio={{ at: audioAt, onTime }}
        media={{ attach, events: mediaEvents }}
      />
    </section>
  );
}

/** What the viewer shows, or how to show something. */
function ViewerCaption({ item }: { item: ViewerItem | null }) {
  return item ? (
    <p className="viewer-caption" data-testid="viewer-caption">
      <strong>{item.title}</strong>
      {item.stimulus === null && <> — {syntheticName(item.trajectory_id)}</>}
    </p>
  ) : (
    <p className="viewer-caption" data-testid="viewer-caption">
      Click a box to play or show it here.
    </p>
  );
}
