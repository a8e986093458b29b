/** The dashboard's breadcrumb trail: links to the views above this one, then where we are. */
import { type AdminView, adminPath } from "../route";
import type { AdminContext } from "./context";

export function Breadcrumbs({
  ctx,
  trail,
  here,
}: {
  ctx: AdminContext;
  /** The views above this one, outermost first, each with its link text. */
  trail: Array<[AdminView, string]>;
  here: string;
}) {
  return (
    <nav aria-label="Breadcrumb" className="crumbs">
      {trail.map(([view, text]) => (
        <span key={adminPath(view)}>
          <a
            href={adminPath(view)}
            onClick={(e) => {
              e.preventDefault();
              ctx.navigate(view);
            }}
          >
            {text}
          </a>{" "}
          ›{" "}
        </span>
      ))}
      {here}
    </nav>
  );
}
