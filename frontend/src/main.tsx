/**
 * One bundle, two apps: the study server serves the same index.html at
 * /p/{token} (the participant) and /admin (the researcher dashboard).
 */
import { StrictMode } from "react";
import { createRoot } from "react-dom/client";
import { AdminApp } from "./admin/AdminApp";
import { LiveRegionProvider } from "./components/LiveRegion";
import { ParticipantApp } from "./participant/ParticipantApp";
import { routeOf } from "./route";
import "./styles.css";

function App() {
  const route = routeOf(window.location.pathname);
  switch (route.app) {
    case "participant":
      return <ParticipantApp token={route.token} />;
    case "admin":
      return <AdminApp />;
    default:
      return (
        <main className="page narrow" data-step="not-found">
          <h1>PrefLab</h1>
          <p>
            This address is not a study page. Participants: open the personal link you were given.
            Researchers: go to <a href="/admin">the dashboard</a>.
          </p>
        </main>
      );
  }
}

const root = document.getElementById("root");
if (!root) throw new Error("index.html has no #root element");
createRoot(root).render(
  <StrictMode>
    <LiveRegionProvider>
      <App />
    </LiveRegionProvider>
  </StrictMode>,
);
