/**
 * The participant's study app at /p/{token}: loads the session document and
 * shows the screen for its step. The server decides the step; a reload asks
 * it again, so a reopened tab lands on the same screen (and the draft in
 * localStorage restores what was on it).
 */
import { useCallback, useEffect, useLayoutEffect, useMemo, useRef, useState } from "react";
import { type ClientEventIn, type ClipEvent, ParticipantApi, type SessionDocument } from "../api";
import { useAnnounce } from "../components/LiveRegion";
import { ClipStore } from "../lib/clips";
import { pageTitle } from "../lib/pageTitle";
import { mediaUrlOf } from "../lib/stimulus";
import { uuid4 } from "../lib/draft";
import { EventBatch, Outbox, retryUntilAnswered } from "../lib/retry";
import { type ParticipantContext, describeError } from "./context";
import { BlockRankingScreen } from "./BlockRankingScreen";
import { ComprehensionScreen } from "./ComprehensionScreen";
import { DeviceCheckScreen } from "./DeviceCheckScreen";
import { ConsentScreen, DoneScreen, InstructionsScreen } from "./PageScreens";
import { QuestionnaireScreen } from "./QuestionnaireScreen";
import { RankingScreen } from "./RankingScreen";
import { SurveyScreen } from "./SurveyScreen";

/** What the outbox calls a batch in a report: "2 plays and 4 viewing records". */
export function describeBatch(batch: ClipEvent[]): string {
  const plays = batch.filter((e) => "play" in e).length;
  const views = batch.length - plays;
  const parts = [
    plays > 0 ? `${plays} play${plays === 1 ? "" : "s"}` : "",
    views > 0 ? `${views} viewing record${views === 1 ? "" : "s"}` : "",
  ];
  return parts.filter(Boolean).join(" and ");
}

function screenKey(doc: SessionDocument): string {
  switch (doc.step) {
    case "ranking":
      return `ranking:${doc.trial?.id}:${doc.query?.id}`;
    case "questionnaire":
      return `questionnaire:${doc.trial?.id}`;
    case "block_ranking":
      return `block_ranking:${doc.block?.index}`;
    default:
      return doc.step;
  }
}

export function ParticipantApp({ token }: { token: string }) {
  const announce = useAnnounce();
  const [doc, setDocState] = useState<SessionDocument | null>(null);
  const [fatal, setFatal] = useState<string | null>(null);
  const [offline, setOffline] = useState<{ attempt: number; delayMs: number } | null>(null);
  const heading = useRef<string>("");

  const api = useMemo(() => new ParticipantApi(token), [token]);
  const hooks = useMemo(
    () => ({
      onRetry: (attempt: number, delayMs: number) => setOffline({ attempt, delayMs }),
      onRecovered: () => {
        setOffline(null);
        announce("The connection is back.");
      },
    }),
    [announce],
  );
  const outbox = useMemo(
    () =>
      new Outbox({
        ...hooks,
        onRejected: (label, error) => {
          // An event the server refused (e.g. a play for a query that has moved on) is dropped,
          // so it cannot hold back the ones behind it.
          console.error(`PrefLab: the server refused ${label}:`, error);
        },
      }),
    [hooks],
  );
  // Plays and the player's viewing records wait a few seconds and go together (one request,
  // not one per event); anything waiting for the outbox, such as a submit, sends them first.
  const events = useMemo(
    () =>
      new EventBatch<ClipEvent>(outbox, {
        label: describeBatch,
        send: (batch) => api.logEvents(batch),
      }),
    [api, outbox],
  );
  // A page being hidden (another tab, a closed window, a reload) may not come back: what is
  // held goes now, as a request that outlives the page.
  useEffect(() => {
    const hidden = (): void => {
      if (document.visibilityState === "hidden") outbox.flushHeld();
    };
    const leaving = (): void => outbox.flushHeld();
    document.addEventListener("visibilitychange", hidden);
    window.addEventListener("pagehide", leaving);
    return () => {
      document.removeEventListener("visibilitychange", hidden);
      window.removeEventListener("pagehide", leaving);
    };
  }, [outbox]);
  // The clip store outlives renders; it asks for a fresh document through this ref.
  const refreshRef = useRef<() => void>(() => undefined);
  const clips = useMemo(
    () =>
      new ClipStore({
        onLinkExpired: () => refreshRef.current(),
        onError: (clipUrl, message) => {
          console.error(`PrefLab: clip ${clipUrl} failed to load: ${message}`);
          // Into the study's data too (client_events), so an analysis can see which
          // participants could not watch which clips. Sent through the outbox, so it
          // survives a lost connection and keeps its place among the other events.
          const event: ClientEventIn = {
            client_event_id: uuid4(),
            kind: "clip_error",
            message: message.slice(0, 500),
            ...(clipUrl.startsWith("/clips/") ? { clip_url: clipUrl } : {}),
          };
          outbox.push("a clip failure report", () => api.logClientEvent(event));
        },
      }),
    [api, outbox],
  );

  const send = useCallback(
    <T,>(attempt: () => Promise<T>): Promise<T> => retryUntilAnswered(attempt, hooks),
    [hooks],
  );

  const setDoc = useCallback((next: SessionDocument) => {
    setDocState(next);
  }, []);

  const refresh = useCallback(async () => {
    try {
      setDocState(await send(() => api.session()));
    } catch (error) {
      setFatal(describeError(error));
    }
  }, [api, send]);

  useEffect(() => {
    refreshRef.current = () => void refresh();
    void refresh();
  }, [refresh]);

  // On a new screen, focus moves to its heading, so keyboard and screen-reader users start at
  // its top; a new step also scrolls to the top, a new query of the same trial does not (the
  // participant keeps their place). A layout effect, so nothing moves after the screen is shown.
  const key = doc ? screenKey(doc) : "";
  const step = doc?.step ?? "";
  const lastStep = useRef("");
  useLayoutEffect(() => {
    if (!key || heading.current === key) return;
    const first = heading.current === "";
    heading.current = key;
    if (step !== lastStep.current && !first) window.scrollTo(0, 0);
    lastStep.current = step;
    const h = document.querySelector<HTMLElement>("main h1, main h2");
    if (h && !first) {
      h.setAttribute("tabindex", "-1");
      h.focus({ preventScroll: true });
    }
  }, [key, step]);

  const title = doc ? pageTitle(doc) : "";
  useEffect(() => {
    if (title) document.title = title;
  }, [title]);

  useEffect(() => {
    // Clips of earlier queries are no longer needed once the study moves on; those of the
    // next trial's first query are fetched while the participant reads or answers.
    if (!doc) return;
    const ahead = doc.prefetch_urls ?? [];
    const keep = [
      ...(doc.query?.candidates.map(mediaUrlOf) ?? []),
      mediaUrlOf(doc.favorite),
      doc.device_check?.test_clip_url ?? null,
      ...ahead,
    ];
    if (doc.step !== "ranking") {
      clips.release(keep);
      clips.preload(ahead, { ahead: true });
    }
  }, [doc, clips]);

  // One context object for the app's life: screens key their effects on it.
  const ctx = useMemo<ParticipantContext>(
    () => ({
      api,
      token,
      clips,
      outbox,
      events,
      storage: window.localStorage,
      send,
      setDoc,
      refresh,
    }),
    [api, token, clips, outbox, events, send, setDoc, refresh],
  );

  if (fatal) {
    return (
      <main className="page narrow" data-step="error">
        <h1>We could not open the study</h1>
        <p role="alert">{fatal}</p>
        <button type="button" onClick={() => window.location.reload()}>
          Try again
        </button>
      </main>
    );
  }

  return (
    <>
      {offline && (
        <div className="banner offline" role="status" data-testid="connection-banner">
          <strong>Connection lost.</strong> Retrying (attempt {offline.attempt}); nothing you did is
          lost, and it will be sent as soon as the server answers.
        </div>
      )}
      {!doc ? (
        <main className="page narrow" data-step="loading" aria-busy="true">
          <p>Loading the study…</p>
        </main>
      ) : (
        <Screen key={key} doc={doc} ctx={ctx} />
      )}
    </>
  );
}

function Screen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  switch (doc.step) {
    case "device_check":
      return <DeviceCheckScreen doc={doc} ctx={ctx} />;
    case "consent":
      return <ConsentScreen doc={doc} ctx={ctx} />;
    case "instructions":
      return <InstructionsScreen doc={doc} ctx={ctx} />;
    case "comprehension":
      return <ComprehensionScreen doc={doc} ctx={ctx} />;
    case "survey":
      return <SurveyScreen doc={doc} ctx={ctx} />;
    case "ranking":
      return <RankingScreen doc={doc} ctx={ctx} />;
    case "questionnaire":
      return <QuestionnaireScreen doc={doc} ctx={ctx} />;
    case "block_ranking":
      return <BlockRankingScreen doc={doc} ctx={ctx} />;
    case "done":
      return <DoneScreen doc={doc} />;
    default:
      // A step this version of the app does not know (a newer server): say so, do not guess.
      return (
        <main className="page narrow" data-step={String(doc.step)}>
          <h1>This page needs an update</h1>
          <p role="alert">
            The study asks for a screen this page cannot show. Reload the page; if this stays, tell
            the researcher.
          </p>
        </main>
      );
  }
}
