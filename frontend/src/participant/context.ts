/**
 * What every participant screen gets from the app shell: the API, a way to
 * send a request through outages, the event outbox (and its batch of plays and
 * viewing records), the clip store, and the session document setter. Screens are like
 * jsPsych plugins: each shows one step of the session document and produces
 * one answer.
 */
import { ApiError, type ClipEvent, type ParticipantApi, type SessionDocument } from "../api";
import type { ClipStore } from "../lib/clips";
import type { KeyValueStore } from "../lib/draft";
import type { EventBatch, Outbox } from "../lib/retry";

export interface ParticipantContext {
  api: ParticipantApi;
  token: string;
  clips: ClipStore;
  outbox: Outbox;
  /** Plays and the clip player's viewing records, held a few seconds and sent together. */
  events: EventBatch<ClipEvent>;
  storage: KeyValueStore;
  /** Send a request, retrying through lost connections (the banner shows meanwhile). */
  send: <T>(attempt: () => Promise<T>) => Promise<T>;
  /** Adopt a session document the server sent. */
  setDoc: (doc: SessionDocument) => void;
  /** Reload the session document from the server. */
  refresh: () => Promise<void>;
}

export function looksLikeSessionDocument(value: unknown): value is SessionDocument {
  return (
    typeof value === "object" &&
    value !== null &&
    typeof (value as Record<string, unknown>).step === "string"
  );
}

/**
 * A 409 carries the current session document (the participant's page was
 * behind, e.g. a second tab moved on); take it from the body, either bare or
 * under `session`.
 */
export function sessionFromConflict(error: unknown): SessionDocument | null {
  if (!(error instanceof ApiError) || error.status !== 409) return null;
  const body = error.body;
  if (looksLikeSessionDocument(body)) return body;
  if (typeof body === "object" && body !== null) {
    const record = body as Record<string, unknown>;
    for (const key of ["session", "detail"]) {
      if (looksLikeSessionDocument(record[key])) return record[key] as SessionDocument;
    }
  }
  return null;
}

/** A sentence for the participant about an error (never a stack trace). */
export function describeError(error: unknown): string {
  if (error instanceof ApiError) {
    if (error.status === 401 || error.status === 403) {
      return "This study link is not valid. Please check the link you were given.";
    }
    return error.message;
  }
  if (error instanceof Error) return error.message;
  return String(error);
}

/** What a screen does with the outcome of a failed submit (see `reportSubmitError`). */
export interface SubmitErrorHandlers {
  setDoc: (doc: SessionDocument) => void;
  setError: (message: string) => void;
  announce: (text: string, urgency?: "polite" | "assertive") => void;
}

/**
 * After a submit failed: when the server says the session has moved on (a
 * 409 with its document), follow it there, announcing `movedOn` if given;
 * otherwise show and announce why, naming the `subject` ("ranking",
 * "answers"): a 422 was refused with the server's reason, anything else
 * could not be sent.
 */
export function reportSubmitError(
  error: unknown,
  subject: "ranking" | "answers",
  handlers: SubmitErrorHandlers,
  movedOn?: string,
): void {
  const current = sessionFromConflict(error);
  if (current) {
    if (movedOn) handlers.announce(movedOn, "assertive");
    handlers.setDoc(current);
    return;
  }
  const verb = subject === "answers" ? "were" : "was";
  const message =
    error instanceof ApiError && error.status === 422
      ? `The ${subject} ${verb} not accepted: ${error.message}`
      : `The ${subject} could not be sent: ${describeError(error)}`;
  handlers.setError(message);
  handlers.announce(message, "assertive");
}
