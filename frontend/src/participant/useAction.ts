/**
 * The requests of a screen that answer with the next session document.
 *
 * `useAction`: one request (consent, the device check), busy
 * while it is under way, its failure as a sentence for the participant; a 409
 * (the session moved on, e.g. in another tab) follows the server.
 */
import { useState } from "react";
import type { SessionDocument } from "../api";
import { prune } from "../lib/draft";
import {
  type ParticipantContext,
  describeError,
  reportSubmitError,
  sessionFromConflict,
} from "./context";

export function useAction(ctx: ParticipantContext): {
  busy: boolean;
  error: string | null;
  setError: (message: string | null) => void;
  run: (attempt: () => Promise<SessionDocument>) => Promise<SessionDocument | null>;
} {
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const run = async (attempt: () => Promise<SessionDocument>): Promise<SessionDocument | null> => {
    setBusy(true);
    setError(null);
    try {
      const next = await ctx.send(attempt);
      ctx.setDoc(next);
      return next;
    } catch (e) {
      const current = sessionFromConflict(e);
      if (current) ctx.setDoc(current);
      else setError(describeError(e));
      return null;
    } finally {
      setBusy(false);
    }
  };
  return { busy, error, setError, run };
}

/**
 * Send the answers of a form screen (questionnaire, comprehension, survey): the events
 * waiting in the outbox go first, the request is resent through outages, the screen's
 * draft is dropped once answered, and a refusal is shown and announced as the server
 * words it (a 409 follows the session instead). `said` gives the announcement for the
 * server's next document.
 */
export function useSubmitAnswers(
  ctx: ParticipantContext,
  announce: (text: string, urgency?: "polite" | "assertive") => void,
): {
  busy: boolean;
  error: string | null;
  submit: (
    attempt: () => Promise<SessionDocument>,
    said?: (next: SessionDocument) => [text: string, urgency: "polite" | "assertive"],
  ) => Promise<void>;
} {
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const submit = async (
    attempt: () => Promise<SessionDocument>,
    said: (next: SessionDocument) => [string, "polite" | "assertive"] = () => [
      "Answers received.",
      "polite",
    ],
  ): Promise<void> => {
    setBusy(true);
    setError(null);
    try {
      await ctx.outbox.idle();
      const next = await ctx.send(attempt);
      prune(ctx.storage, ctx.token, null);
      announce(...said(next));
      setBusy(false);
      ctx.setDoc(next);
    } catch (e) {
      setBusy(false);
      reportSubmitError(e, "answers", { setDoc: ctx.setDoc, setError, announce });
    }
  };
  return { busy, error, submit };
}
