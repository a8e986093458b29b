/**
 * One request of a screen that answers with the next session document: busy
 * while it is under way, its failure as a sentence for the participant; a 409
 * (the session moved on, e.g. in another tab) follows the server.
 */
import { useState } from "react";
import type { SessionDocument } from "../api";
import { type ParticipantContext, describeError, sessionFromConflict } from "./context";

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
