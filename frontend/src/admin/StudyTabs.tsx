/** The two views of one study: its overview (participants, live plots, export) and its analysis. */
import { type AdminView, adminPath } from "../route";
import type { AdminContext } from "./context";

export function StudyTabs({
  ctx,
  studyId,
  current,
}: {
  ctx: AdminContext;
  studyId: string;
  current: "study" | "analysis";
}) {
  const tabs: Array<[AdminView, string]> = [
    [{ name: "study", study_id: studyId }, "Overview"],
    [{ name: "analysis", study_id: studyId }, "Analysis"],
  ];
  return (
    <nav aria-label="Study views" className="study-tabs">
      {tabs.map(([view, text]) => (
        <a
          key={view.name}
          href={adminPath(view)}
          data-testid={`tab-${view.name}`}
          aria-current={view.name === current ? "page" : undefined}
          onClick={(e) => {
            e.preventDefault();
            ctx.navigate(view);
          }}
        >
          {text}
        </a>
      ))}
    </nav>
  );
}
