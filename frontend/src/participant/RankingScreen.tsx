/**
 * The ranking screen (the paper's interface): k candidate boxes, a large
 * viewer, the ranking row (least preferred left, most preferred right,
 * numbered with the export's ranks), a Favorite box, View Predicted Best,
 * Submit / Reset / Finish this trial (which asks first). On a laptop screen
 * the viewer, the candidates, the ranking row and Submit are visible together;
 * on a phone they stack in one column.
 *
 * Produces one ranking per query: `{query_id, ranking (most preferred first),
 * client_event_id, plays, elapsed_ms, timing}`, `timing` being the moments of
 * the query on this page's performance.now() clock. Favorite changes and
 * predicted-best views are sent as they happen (through the outbox); plays
 * and the viewer's viewing records (play, pause, seek, ended with the watched
 * fraction) are held a few seconds and sent together, always before the
 * submit. When the query has `require_full_view`, Submit waits until every
 * candidate's clip has played to its end once.
 *
 * Every stimulus kind goes through the same paths (lib/stimulus.ts): a video,
 * image or audio file is preloaded and must be loaded before its box can be
 * ranked; a live item is drawn by its renderer and can be ranked at once.
 * Enter or Space on a focused box plays (or shows) it.
 *
 * The board itself is in ranking/: RankingBoard shows it, useRankingBoard holds its state.
 */
import type { SessionDocument } from "../api";
import type { ParticipantContext } from "./context";
import { RankingBoard } from "./ranking/RankingBoard";

export function RankingScreen({ doc, ctx }: { doc: SessionDocument; ctx: ParticipantContext }) {
  const query = doc.query;
  const trial = doc.trial;
  if (!query || !trial) {
    return (
      <main className="page narrow" data-step="ranking">
        <h1>Preparing the next query…</h1>
        <button type="button" onClick={() => void ctx.refresh()}>
          Check again
        </button>
      </main>
    );
  }
  return <RankingBoard doc={doc} ctx={ctx} />;
}
