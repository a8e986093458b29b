/**
 * The device screen before consent: checks the window's size, the input
 * devices, whether the clips' format can play, and (when the protocol asks)
 * loads a real test clip the way the study's clips are loaded (fetched
 * whole, played from memory, muted, inline) and plays it.
 *
 * Produces `POST device-check {viewport_width, viewport_height, pointer,
 * can_play, clip_loaded, user_agent}`; the server decides. A device that
 * passes goes on to consent; one that does not stays here with the server's
 * reasons, may check again (after resizing the window, say), or leave
 * (`leave: true`), which ends the session as screened out.
 */
import { useCallback, useEffect, useRef, useState } from "react";
import type { DeviceCheckIn, SessionDocument } from "../api";
import { Confirm } from "../components/Confirm";
import { FormFooter } from "../components/FormFooter";
import { useAnnounce } from "../components/LiveRegion";
import type { ClipStore } from "../lib/clips";
import { POINTER_NAMES, browserEnv, deviceReport, requirementsMet } from "../lib/device";
import { listLabels } from "../lib/viewing";
import type { ParticipantContext } from "./context";
import { useAction } from "./useAction";

/** How long the test clip may take to download, and then to start playing. */
const CLIP_LOAD_MS = 20_000;
const CLIP_PLAY_MS = 8_000;

type Report = Omit<DeviceCheckIn, "leave">;

/** Wait until the store has the clip (or gave up on it), or `ms` pass. */
function loadedClip(clips: ClipStore, url: string, ms: number): Promise<string | null> {
  return new Promise((resolve) => {
    let timer = 0;
    let unsubscribe = (): void => undefined;
    const finish = (value: string | null): void => {
      window.clearTimeout(timer);
      unsubscribe();
      resolve(value);
    };
    const check = (): void => {
      const state = clips.get(url);
      if (state?.status === "loaded") finish(state.object_url);
      else if (state?.status === "error") finish(null);
    };
    unsubscribe = clips.subscribe(check);
    timer = window.setTimeout(() => finish(null), ms);
    if (clips.get(url)?.status === "error") clips.retry(url);
    else clips.preload([url]);
    check();
  });
}

/**
 * Play `src` in `video` (muted, inline) until its time advances. Where the browser refuses to
 * start a video by itself (iOS Low Power Mode), `onBlocked` is called and the check waits for
 * the participant to press play; otherwise it gives up after `ms`.
 */
function playsIn(
  video: HTMLVideoElement,
  src: string,
  ms: number,
  onBlocked: () => void,
): Promise<boolean> {
  return new Promise((resolve) => {
    let timer = 0;
    const finish = (ok: boolean): void => {
      window.clearTimeout(timer);
      video.removeEventListener("timeupdate", advanced);
      video.removeEventListener("ended", ended);
      video.removeEventListener("error", failed);
      resolve(ok);
    };
    const advanced = (): void => {
      if (video.currentTime > 0) finish(true);
    };
    const ended = (): void => finish(true);
    const failed = (): void => finish(false);
    video.addEventListener("timeupdate", advanced);
    video.addEventListener("ended", ended);
    video.addEventListener("error", failed);
    timer = window.setTimeout(() => finish(false), ms);
    video.muted = true;
    video.defaultMuted = true;
    video.playsInline = true;
    if (video.src !== src) video.src = src;
    video.currentTime = 0;
    video.play().catch((error: unknown) => {
      if (error instanceof DOMException && error.name === "NotAllowedError") {
        window.clearTimeout(timer);
        onBlocked();
      } else if (!(error instanceof DOMException && error.name === "AbortError")) {
        finish(false);
      }
    });
  });
}

export function DeviceCheckScreen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const need = doc.device_check;
  const announce = useAnnounce();
  const { busy, error, run } = useAction(ctx);
  const [phase, setPhase] = useState<"checking" | "sending" | "done">("checking");
  const [report, setReport] = useState<Report | null>(null);
  const [blocked, setBlocked] = useState(false);
  const [confirmLeave, setConfirmLeave] = useState(false);
  const video = useRef<HTMLVideoElement | null>(null);
  const started = useRef(false);
  const attachVideo = useCallback((v: HTMLVideoElement | null) => {
    video.current = v;
    // Older iOS Safari only knows the prefixed attribute.
    v?.setAttribute("webkit-playsinline", "");
  }, []);

  const check = useCallback(async (): Promise<void> => {
    if (!need) return;
    setPhase("checking");
    setConfirmLeave(false);
    announce("Checking your browser and screen…");
    let clipLoaded: boolean | null = null;
    if (need.test_clip_url && video.current) {
      const src = await loadedClip(ctx.clips, need.test_clip_url, CLIP_LOAD_MS);
      clipLoaded =
        src !== null &&
        (await playsIn(video.current, src, CLIP_PLAY_MS, () => {
          setBlocked(true);
          announce("Press the play button of the test video.", "assertive");
        }));
      setBlocked(false);
    }
    const measured = deviceReport(browserEnv(), need.clip_type, clipLoaded);
    setReport(measured);
    setPhase("sending");
    const next = await run(() => ctx.api.checkDevice({ ...measured, leave: false }));
    setPhase("done");
    if (next?.step === "device_check") {
      announce("This device does not meet the study's requirements; the reasons are listed.");
    }
  }, [need, ctx, run, announce]);

  useEffect(() => {
    // Once, when the screen opens (a development build mounts it twice).
    if (started.current) return;
    started.current = true;
    void check();
  }, [check]);

  if (!need) {
    return (
      <main className="page narrow" data-step="device_check">
        <h1>Checking your device</h1>
        <p role="alert">The device check could not be loaded.</p>
        <button type="button" onClick={() => void ctx.refresh()}>
          Try again
        </button>
      </main>
    );
  }

  const met = report ? requirementsMet(need, report) : null;
  const problems = phase === "done" ? need.problems : [];
  const checking = phase !== "done";
  const mark = (ok: boolean | null | undefined): string =>
    checking || ok === undefined || ok === null ? "…" : ok ? "✓" : "✗";
  const pointerNeed = listLabels(
    need.pointer.map((p) => POINTER_NAMES[p]),
    "or",
  );

  return (
    <main className="page narrow" data-step="device_check" aria-busy={checking}>
      <h1>Checking your device</h1>
      <p>
        Before the study begins, this page checks that your browser and screen can show the study's
        videos. It takes a few seconds.
      </p>
      <ul className="device-checks" data-testid="device-checks">
        {(need.min_width > 0 || need.min_height > 0) && (
          <li data-check="size" data-ok={met?.size ?? undefined}>
            <span className="check-mark" aria-hidden="true">
              {mark(met?.size)}
            </span>{" "}
            Browser window of at least {need.min_width} × {need.min_height} pixels
            {report && (
              <span className="hint">
                {" "}
                (this one: {report.viewport_width} × {report.viewport_height})
              </span>
            )}
          </li>
        )}
        <li data-check="pointer" data-ok={met?.pointer ?? undefined}>
          <span className="check-mark" aria-hidden="true">
            {mark(met?.pointer)}
          </span>{" "}
          Used with {pointerNeed}
        </li>
        <li data-check="format" data-ok={met?.format ?? undefined}>
          <span className="check-mark" aria-hidden="true">
            {mark(met?.format)}
          </span>{" "}
          Plays the study's video format (H.264 in MP4)
        </li>
        {need.test_clip_url && (
          <li data-check="clip" data-ok={met?.clip ?? undefined}>
            <span className="check-mark" aria-hidden="true">
              {mark(met?.clip)}
            </span>{" "}
            Loads and plays a test video
          </li>
        )}
      </ul>
      {need.test_clip_url && (
        <figure className="device-test">
          <video
            ref={attachVideo}
            className="device-test-video"
            data-testid="device-test-video"
            muted
            playsInline
            controls={blocked}
            preload="auto"
            width={160}
            height={120}
            aria-label="Test video (no sound)"
          />
          <figcaption className="hint">Test video (no sound)</figcaption>
          {blocked && (
            <p>
              <button
                type="button"
                className="primary"
                onClick={() => void video.current?.play().catch(() => undefined)}
              >
                Play the test video
              </button>
            </p>
          )}
        </figure>
      )}
      {checking && (
        <p role="status" data-testid="device-status">
          {phase === "sending" || busy ? "Sending the result…" : "Checking…"}
        </p>
      )}
      {problems.length > 0 && (
        <div className="device-problems" role="alert" data-testid="device-problems">
          <p>
            <strong>This device cannot be used for the study as it is:</strong>
          </p>
          <ul>
            {problems.map((p) => (
              <li key={p}>{p[0]?.toUpperCase() + p.slice(1)}.</li>
            ))}
          </ul>
          <p>
            You may be able to fix this (make the browser window larger, or open the study link on
            another device), then check again.
          </p>
        </div>
      )}
      <FormFooter
        error={error}
        // The ways on are offered once the check is over and the device did not pass.
        showActions={phase === "done" && (problems.length > 0 || Boolean(error))}
        confirm={
          confirmLeave && (
            <Confirm
              id="leave-q"
              question="Leave the study?"
              backLabel="Back"
              onBack={() => setConfirmLeave(false)}
              confirmLabel="Yes, leave the study"
              confirmTestId="device-leave-confirm"
              disabled={busy || !report}
              onConfirm={() =>
                report && void run(() => ctx.api.checkDevice({ ...report, leave: true }))
              }
            >
              It ends here for you; the next page shows the code to return, if the study has one.
            </Confirm>
          )
        }
        secondary={{
          testId: "device-leave",
          label: "I cannot meet these",
          disabled: !report,
          onClick: () => setConfirmLeave(true),
        }}
        primary={{
          testId: "device-recheck",
          label: "Check again",
          busy,
          onClick: () => void check(),
        }}
      />
    </main>
  );
}
