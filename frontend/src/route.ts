/** Which app a path belongs to, and the participant token or admin sub-route in it. */

export type Route =
  { app: "participant"; token: string } | { app: "admin"; view: AdminView } | { app: "none" };

export type AdminView =
  | { name: "studies" }
  | { name: "study"; study_id: string }
  | { name: "analysis"; study_id: string }
  | { name: "participant"; study_id: string; participant_id: string };

export function routeOf(pathname: string): Route {
  const parts = pathname.split("/").filter(Boolean).map(decodeURIComponent);
  if (parts[0] === "p" && parts.length === 2 && parts[1]) {
    return { app: "participant", token: parts[1] };
  }
  if (parts[0] === "admin") return { app: "admin", view: adminViewOf(parts.slice(1)) };
  return { app: "none" };
}

function adminViewOf(parts: string[]): AdminView {
  if (parts[0] === "studies" && parts[1]) {
    if (parts[2] === "analysis" && parts.length === 3) {
      return { name: "analysis", study_id: parts[1] };
    }
    if (parts[2] === "participants" && parts[3]) {
      return { name: "participant", study_id: parts[1], participant_id: parts[3] };
    }
    return { name: "study", study_id: parts[1] };
  }
  return { name: "studies" };
}

export function adminPath(view: AdminView): string {
  switch (view.name) {
    case "studies":
      return "/admin";
    case "study":
      return `/admin/studies/${encodeURIComponent(view.study_id)}`;
    case "analysis":
      return `/admin/studies/${encodeURIComponent(view.study_id)}/analysis`;
    case "participant":
      return `/admin/studies/${encodeURIComponent(view.study_id)}/participants/${encodeURIComponent(view.participant_id)}`;
  }
}
