/**
 * The browser tab's title for a participant's screen: what the screen is, then
 * the study's title ("Trial 1 of 2 · Handover study"), so a participant with
 * several tabs open, or a screen reader announcing the page, knows where they are.
 */

/** The parts of a session document the title is made from. */
export interface TitleSource {
  step: string;
  study: { title: string };
  block?: { index: number; n_blocks: number; n_trials: number } | null;
  trial?: { index: number; label: string } | null;
}

const STEP_TITLES: Record<string, string> = {
  device_check: "Device check",
  consent: "Consent",
  instructions: "Instructions",
  comprehension: "Check your understanding",
  questionnaire: "Questionnaire",
  block_ranking: "Compare the trials",
  survey: "A few questions",
  done: "Done",
};

export function pageTitle(doc: TitleSource): string {
  const study = doc.study.title.trim() || "Study";
  let screen = STEP_TITLES[doc.step] ?? "";
  if (doc.step === "ranking" && doc.trial) {
    screen = doc.trial.label || `Trial ${doc.trial.index + 1}`;
    if (doc.block) screen += ` of ${doc.block.n_trials}`;
    if (doc.block && doc.block.n_blocks > 1) {
      screen = `Part ${doc.block.index + 1} of ${doc.block.n_blocks}, ${screen}`;
    }
  }
  return screen ? `${screen} · ${study}` : study;
}
