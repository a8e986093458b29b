/**
 * The `pylips-face` live renderer: a robot face drawn by PyLips' own canvas code
 * (pylips/face/static/js/canvasFace.js, MIT), which the study server serves from the
 * installed pylips package under /vendor/pylips/. PyLips draws a full-window face whose
 * sizes are in screen pixels, so it is framed here at a fixed screen size
 * (/pylips-face.html) and scaled to the viewer's width, which shows every face at the same
 * proportions whatever the participant's window.
 *
 * An item's face is PyLips' parameter set: the domain's shared parameters
 * (`renderer_options.fixed_parameters`, PyLips' default face) with the item's own values
 * (`parameters`, named by `parameter_names`, in PyLips' units) put over them.
 */
import { useEffect, useMemo, useRef, useState } from "react";
import type { StimulusOut } from "../../api";
import type { LiveRendererProps } from "./index";

/** The screen PyLips' faces are designed for (its face-design page's default window). */
export const FACE_WIDTH = 1024;
export const FACE_HEIGHT = 600;
const PAGE = "/pylips-face.html";

type FaceParameters = Record<string, number | string | boolean>;

/** The PyLips parameter set of an item, or an error naming what is wrong with it. */
export function faceParameters(stimulus: StimulusOut): FaceParameters | string {
  const names = stimulus.parameter_names ?? [];
  const values = stimulus.parameters ?? [];
  if (names.length === 0 || names.length !== values.length) {
    return `the face has ${values.length} parameters for ${names.length} names`;
  }
  const options = stimulus.renderer_options ?? {};
  const shared = (options.fixed_parameters ?? {}) as Record<string, unknown>;
  const face: FaceParameters = {};
  for (const [name, value] of Object.entries(shared)) {
    if (typeof value === "number" || typeof value === "string" || typeof value === "boolean") {
      face[name] = value;
    }
  }
  for (let i = 0; i < names.length; i += 1) {
    const value = values[i];
    if (typeof value !== "number" || !Number.isFinite(value)) {
      return `parameter ${names[i]} is not a number`;
    }
    face[names[i] as string] = value;
  }
  return face;
}

export function PylipsFace({ stimulus, title, showId, onShown, onError }: LiveRendererProps) {
  const frame = useRef<HTMLIFrameElement | null>(null);
  const box = useRef<HTMLDivElement | null>(null);
  const [ready, setReady] = useState(false);
  const [scale, setScale] = useState(0.5);
  const face = useMemo(() => faceParameters(stimulus), [stimulus]);
  const callbacks = useRef({ onShown, onError });
  callbacks.current = { onShown, onError };

  // The frame's messages: ready once PyLips' canvas exists, drawn once a face is on screen.
  useEffect(() => {
    const onMessage = (event: MessageEvent): void => {
      if (event.origin !== window.location.origin) return;
      if (event.source !== frame.current?.contentWindow) return;
      const data = event.data as { type?: string; id?: string | null; message?: string };
      if (data?.type === "preflab:pylips-face:ready") setReady(true);
      else if (data?.type === "preflab:pylips-face:drawn" && data.id) {
        callbacks.current.onShown(data.id);
      } else if (data?.type === "preflab:pylips-face:error") {
        callbacks.current.onError(
          `PyLips' face drawing could not run (${data.message ?? "unknown error"})`,
        );
      }
    };
    window.addEventListener("message", onMessage);
    return () => window.removeEventListener("message", onMessage);
  }, []);

  useEffect(() => {
    if (typeof face === "string") callbacks.current.onError(`This face cannot be drawn: ${face}.`);
  }, [face]);

  useEffect(() => {
    const target = frame.current?.contentWindow;
    if (!ready || !target || typeof face === "string") return;
    target.postMessage(
      { type: "preflab:pylips-face", id: showId, parameters: face },
      window.location.origin,
    );
  }, [ready, face, showId]);

  // Scale the fixed-size face to the width the viewer gives it.
  useEffect(() => {
    const el = box.current;
    if (!el) return;
    const fit = (): void => setScale(Math.min(1, el.clientWidth / FACE_WIDTH) || 0.5);
    fit();
    const observer = new ResizeObserver(fit);
    observer.observe(el);
    return () => observer.disconnect();
  }, []);

  return (
    <div
      ref={box}
      className="live-face"
      role="img"
      aria-label={`${title}: a robot face`}
      data-ready={ready ? "true" : "false"}
      style={{ height: `${Math.round(FACE_HEIGHT * scale)}px` }}
    >
      <iframe
        ref={frame}
        src={PAGE}
        title={`${title}: robot face`}
        width={FACE_WIDTH}
        height={FACE_HEIGHT}
        tabIndex={-1}
        aria-hidden="true"
        onError={() => callbacks.current.onError("the face page did not load")}
        style={{ transform: `scale(${scale})` }}
      />
    </div>
  );
}
