/**
 * Screen-reader announcements. One polite and one assertive live region live
 * at the root of the page for its whole life (regions created together with
 * their text are often not read), and `announce` sets their text.
 */
import type { ReactNode } from "react";
import { createContext, useCallback, useContext, useMemo, useRef, useState } from "react";

type Announce = (text: string, urgency?: "polite" | "assertive") => void;

const AnnounceContext = createContext<Announce>(() => undefined);

export function useAnnounce(): Announce {
  return useContext(AnnounceContext);
}

export function LiveRegionProvider({ children }: { children: ReactNode }) {
  const [polite, setPolite] = useState("");
  const [assertive, setAssertive] = useState("");
  const counter = useRef(0);
  const announce = useCallback<Announce>((text, urgency = "polite") => {
    // A trailing zero-width toggle makes a repeated sentence count as new text.
    counter.current += 1;
    const value = counter.current % 2 === 0 ? text : `${text}\u200b`;
    if (urgency === "assertive") setAssertive(value);
    else setPolite(value);
  }, []);
  const value = useMemo(() => announce, [announce]);
  return (
    <AnnounceContext.Provider value={value}>
      {children}
      <div className="sr-only" aria-live="polite" aria-atomic="true" data-testid="live-polite">
        {polite}
      </div>
      <div
        className="sr-only"
        aria-live="assertive"
        aria-atomic="true"
        data-testid="live-assertive"
      >
        {assertive}
      </div>
    </AnnounceContext.Provider>
  );
}
