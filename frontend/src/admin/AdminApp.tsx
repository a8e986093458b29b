/**
 * The researcher dashboard at /admin: token login, studies, one study's
 * participants, live plots and exports, its live analysis, and a participant's timeline.
 */
import { useCallback, useEffect, useMemo, useState } from "react";
import { ApiError, ResearcherApi } from "../api";
import { type AdminView, adminPath, routeOf } from "../route";
import { AnalysisScreen } from "./AnalysisScreen";
import type { AdminContext } from "./context";
import { ParticipantTimeline } from "./ParticipantTimeline";
import { StudiesScreen } from "./StudiesScreen";
import { StudyScreen } from "./StudyScreen";

const TOKEN_KEY = "preflab.admin_token";

function currentView(): AdminView {
  const route = routeOf(window.location.pathname);
  return route.app === "admin" ? route.view : { name: "studies" };
}

export function AdminApp() {
  const [token, setToken] = useState<string | null>(() => {
    try {
      return window.sessionStorage.getItem(TOKEN_KEY);
    } catch {
      return null;
    }
  });
  const [view, setView] = useState<AdminView>(currentView);

  useEffect(() => {
    const onPop = (): void => setView(currentView());
    window.addEventListener("popstate", onPop);
    return () => window.removeEventListener("popstate", onPop);
  }, []);

  const navigate = useCallback((next: AdminView) => {
    window.history.pushState(null, "", adminPath(next));
    setView(next);
    window.scrollTo(0, 0);
  }, []);

  const logout = useCallback(() => {
    try {
      window.sessionStorage.removeItem(TOKEN_KEY);
    } catch {
      // Storage unavailable: the token only lived in memory anyway.
    }
    setToken(null);
  }, []);

  const ctx = useMemo<AdminContext | null>(
    () => (token ? { api: new ResearcherApi(token), navigate, onUnauthorized: logout } : null),
    [token, navigate, logout],
  );

  if (!ctx) {
    return (
      <Login
        onLogin={(t) => {
          try {
            window.sessionStorage.setItem(TOKEN_KEY, t);
          } catch {
            // Without storage the login lasts until the tab is reloaded.
          }
          setToken(t);
        }}
      />
    );
  }

  return (
    <div className="admin">
      <header className="admin-bar">
        <a
          href="/admin"
          className="brand"
          onClick={(e) => {
            e.preventDefault();
            navigate({ name: "studies" });
          }}
        >
          PrefLab · researcher dashboard
        </a>
        <button type="button" className="secondary small" data-testid="logout" onClick={logout}>
          Log out
        </button>
      </header>
      {view.name === "studies" && <StudiesScreen ctx={ctx} />}
      {view.name === "study" && <StudyScreen ctx={ctx} studyId={view.study_id} />}
      {view.name === "analysis" && <AnalysisScreen ctx={ctx} studyId={view.study_id} />}
      {view.name === "participant" && (
        <ParticipantTimeline
          ctx={ctx}
          studyId={view.study_id}
          participantId={view.participant_id}
        />
      )}
    </div>
  );
}

function Login({ onLogin }: { onLogin: (token: string) => void }) {
  const [value, setValue] = useState("");
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  const submit = async (): Promise<void> => {
    const token = value.trim();
    if (!token) {
      setError("Enter your researcher token.");
      return;
    }
    setBusy(true);
    setError(null);
    try {
      await new ResearcherApi(token).studies();
      onLogin(token);
    } catch (e) {
      setBusy(false);
      setError(
        e instanceof ApiError && (e.status === 401 || e.status === 403)
          ? "That token was not accepted. Create one with `preflab admin create-token`."
          : `The server could not be reached: ${e instanceof Error ? e.message : String(e)}`,
      );
    }
  };

  return (
    <main className="page narrow" data-step="admin-login">
      <h1>Researcher dashboard</h1>
      <form
        className="login"
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
      >
        <label htmlFor="admin-token">Researcher token</label>
        <input
          id="admin-token"
          type="password"
          autoComplete="current-password"
          value={value}
          onChange={(e) => setValue(e.target.value)}
          data-testid="admin-token"
          aria-invalid={error ? true : undefined}
          aria-describedby={error ? "login-error" : "login-help"}
        />
        <p id="login-help" className="hint">
          The token printed by <code>preflab serve --dev</code> or created with{" "}
          <code>preflab admin create-token</code>. It is kept only for this browser tab.
        </p>
        {error && (
          <p id="login-error" className="error" role="alert">
            {error}
          </p>
        )}
        <button type="submit" className="primary" data-testid="admin-login" disabled={busy}>
          {busy ? "Checking…" : "Log in"}
        </button>
      </form>
    </main>
  );
}
