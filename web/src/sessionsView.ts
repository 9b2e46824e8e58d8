// The sessions panel: the site's sessions from REST, one ended session's
// sources, and the changes between two (by default the last two ended).
import { api } from "./api.js";
import { $, showStatus } from "./dom.js";
import { formatTime } from "./format.js";
import { drawSources } from "./sourcesView.js";
import { minConfidence, sourceMethod, view } from "./state.js";
import { closeTimeline, openTimeline } from "./timelineView.js";

let sessionsTimer: number | undefined;
// Fetched again 200 ms after the last call (session events come in bursts).
export function refreshSessions(): Promise<void> {
  window.clearTimeout(sessionsTimer);
  return new Promise((resolve) => {
    sessionsTimer = window.setTimeout(async () => {
      try {
        view.sessions = await api.sessions(view.site);
        drawSessions();
      } catch (e) {
        showStatus(String(e));
      }
      resolve();
    }, 200);
  });
}

export function drawSessions(): void {
  const body = $("sessions").querySelector("tbody")!;
  body.replaceChildren(
    ...view.sessions.map((s) => {
      const row = document.createElement("tr");
      const cells = [String(s.id), s.robot, formatTime(s.started_at, view.timeZone), s.ended_at ? formatTime(s.ended_at, view.timeZone) : s.status];
      row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
      const td = document.createElement("td");
      const button = Object.assign(document.createElement("button"), { textContent: "sources", disabled: !s.ended_at });
      button.title = s.ended_at ? `the sources as the map showed them at the end of session ${s.id}` : "the session has not ended";
      button.addEventListener("click", () => void showSession(s.id));
      const timeline = Object.assign(document.createElement("button"), { textContent: "timeline", disabled: !s.frame_count });
      timeline.title = `scrub through session ${s.id}: the robot's path and what it heard, frame by frame, and the site's sources as they stood`;
      timeline.addEventListener("click", () => void openTimeline(view.site, s.id));
      td.append(button, " ", timeline);
      row.append(td);
      return row;
    }),
  );
  // By default the last two ended sessions; a choice the user made stays.
  const ended = view.sessions.filter((s) => s.ended_at);
  for (const [id, pick] of [["from-session", ended.length - 2], ["to-session", ended.length - 1]] as const) {
    const select = $<HTMLSelectElement>(id);
    const keep = select.dataset.chosen === "yes" ? select.value : "";
    select.replaceChildren(...ended.map((s) => new Option(`${s.id} (${s.robot})`, String(s.id))));
    if (keep && ended.some((s) => String(s.id) === keep)) select.value = keep;
    else if (pick >= 0) select.value = String(ended[pick].id);
  }
}

async function showSession(id: number): Promise<void> {
  try {
    view.mode = { kind: "session", id, sources: await api.sources(view.site, sourceMethod(), id, minConfidence()) };
    drawSources();
  } catch (e) {
    showStatus(String(e));
  }
}

for (const id of ["from-session", "to-session"]) $(id).addEventListener("change", () => ($(id).dataset.chosen = "yes"));
$("compare").addEventListener("click", async () => {
  const from = Number($<HTMLSelectElement>("from-session").value);
  const to = Number($<HTMLSelectElement>("to-session").value);
  if (!from || !to) return showStatus("two ended sessions are needed to compare");
  try {
    view.mode = { kind: "changes", from, to, changes: (await api.changes(view.site, sourceMethod(), from, to)).changes };
    drawSources();
  } catch (e) {
    showStatus(String(e));
  }
});
$("live").addEventListener("click", () => {
  closeTimeline(); // back to live itself when the timeline was shown
  if (view.mode.kind === "live") return;
  view.mode = { kind: "live" };
  drawSources();
});
