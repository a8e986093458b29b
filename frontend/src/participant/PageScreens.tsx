/** The text pages of a session: consent, instructions, and the completion screen. */
import { useEffect, useState } from "react";
import type { SessionDocument } from "../api";
import { Confirm } from "../components/Confirm";
import { FormFooter } from "../components/FormFooter";
import { useAnnounce } from "../components/LiveRegion";
import { TextBlock } from "../components/TextBlock";
import type { ParticipantContext } from "./context";
import { useAction } from "./useAction";

export function ConsentScreen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const { busy, error, run } = useAction(ctx);
  const [confirmDecline, setConfirmDecline] = useState(false);
  const page = doc.consent;
  const declineLabel = page?.decline_label || "I do not agree";
  return (
    <main className="page narrow" data-step="consent">
      <h1>{page?.title || "Consent to take part"}</h1>
      <div className="prose">
        <TextBlock text={page?.text ?? ""} />
      </div>
      <FormFooter
        error={error}
        confirm={
          confirmDecline && (
            <Confirm
              id="decline-q"
              question="Not take part?"
              backLabel="Back to the consent form"
              onBack={() => setConfirmDecline(false)}
              confirmLabel="Yes, I do not want to take part"
              confirmTestId="consent-decline-confirm"
              disabled={busy}
              onConfirm={() => void run(() => ctx.api.consent(false))}
            >
              The study ends here and this link cannot be used again.
            </Confirm>
          )
        }
        secondary={{
          testId: "consent-decline",
          label: declineLabel,
          onClick: () => setConfirmDecline(true),
        }}
        primary={{
          testId: "consent-agree",
          label: page?.button_label || "I agree",
          busy,
          onClick: () => void run(() => ctx.api.consent(true)),
        }}
      />
    </main>
  );
}

export function InstructionsScreen({
  doc,
  ctx,
}: {
  doc: SessionDocument;
  ctx: ParticipantContext;
}) {
  const { busy, error, run } = useAction(ctx);
  const page = doc.instructions;
  return (
    <main className="page narrow" data-step="instructions">
      <h1>{page?.title || "Instructions"}</h1>
      <div className="prose">
        <TextBlock text={page?.text ?? ""} />
      </div>
      <section className="howto" aria-labelledby="howto-title">
        <h2 id="howto-title">Using the ranking screen</h2>
        <ul>
          <li>Click or tap a box to play its clip in the large viewer.</li>
          <li>
            Drag the boxes into the ranking row: the one you like <strong>least on the left</strong>
            , the one you like <strong>most on the right</strong>. The ranks are numbered from the
            right: rank 1 is the one you like most. On a phone the ranks are listed with rank 1 on
            top, and tapping a box&apos;s rank number puts it there.
          </li>
          <li>
            Drag a box onto <strong>Favorite</strong> (or press its ☆ button) to keep a copy you can
            replay later; the favorite stays for the rest of the trial and you can replace it.
          </li>
          <li>
            <strong>View Predicted Best</strong> plays the clip the robot currently thinks you like
            most.
          </li>
          <li>
            Without a mouse: Tab to a box, press Enter to play it, a number key (1, 2, 3…) to give
            it that rank (1 = most preferred), 0 to take it out, the arrow keys to shift it left or
            right, and F to make it your favorite; the next unranked box then has the focus. Each
            box also has buttons for the ranks.
          </li>
        </ul>
      </section>
      <FormFooter
        error={error}
        primary={{
          testId: "instructions-done",
          label: page?.button_label || "Start",
          busy,
          onClick: () => void run(() => ctx.api.instructionsDone()),
        }}
      />
    </main>
  );
}

/** Long enough to read and copy the code before the study platform takes over. */
const REDIRECT_SECONDS = 10;

type OutcomeName = NonNullable<SessionDocument["completion"]>["status"];

/** What each way of ending is called on the end page; the message itself is the protocol's. */
const OUTCOME_PAGES: Record<OutcomeName, { title: string; code: string; ended: string }> = {
  completed: {
    title: "The study is complete",
    code: "Your completion code",
    ended: "The study is complete.",
  },
  declined: {
    title: "Thank you for your time",
    code: "Your code",
    ended: "You chose not to take part.",
  },
  screened_out: {
    title: "Thank you for your interest",
    code: "Your code",
    ended: "This study cannot go on in this session.",
  },
  timed_out: {
    title: "This session has ended",
    code: "Your code",
    ended: "This session has ended.",
  },
};

export function DoneScreen({ doc }: { doc: SessionDocument }) {
  const announce = useAnnounce();
  const completion = doc.completion;
  const outcome: OutcomeName = completion?.status ?? "completed";
  const page = OUTCOME_PAGES[outcome] ?? OUTCOME_PAGES.completed;
  const redirect = completion?.redirect_url ?? null;
  const [seconds, setSeconds] = useState(redirect ? REDIRECT_SECONDS : 0);
  const [copied, setCopied] = useState(false);

  useEffect(() => {
    if (!redirect) return;
    announce(`${page.ended} You will be taken back in ${REDIRECT_SECONDS} seconds.`);
    const timer = window.setInterval(() => setSeconds((s) => Math.max(0, s - 1)), 1000);
    return () => window.clearInterval(timer);
  }, [redirect, announce, page.ended]);

  useEffect(() => {
    if (redirect && seconds === 0) window.location.assign(redirect);
  }, [redirect, seconds]);

  const copy = async (): Promise<void> => {
    if (!completion?.code) return;
    try {
      await navigator.clipboard.writeText(completion.code);
      setCopied(true);
      announce("Code copied.");
    } catch {
      announce("Copying is not allowed here; please select the code and copy it by hand.");
    }
  };

  return (
    <main className="page narrow" data-step="done" data-outcome={outcome}>
      <h1>{page.title}</h1>
      <div className="prose" data-testid="outcome-message">
        <TextBlock
          text={
            completion?.message ||
            (outcome === "completed"
              ? "All your answers have been received. Thank you for taking part."
              : "")
          }
        />
      </div>
      {completion?.code && (
        <section className="completion" aria-labelledby="code-title">
          <h2 id="code-title">{page.code}</h2>
          <p className="code" data-testid="completion-code">
            {completion.code}
          </p>
          <button type="button" onClick={() => void copy()}>
            {copied ? "Copied" : "Copy the code"}
          </button>
        </section>
      )}
      {redirect && (
        <p>
          You will be taken back in {seconds} s, or{" "}
          <a href={redirect} data-testid="completion-redirect">
            continue now
          </a>
          .
        </p>
      )}
      {!redirect && <p>You can close this window.</p>}
    </main>
  );
}
