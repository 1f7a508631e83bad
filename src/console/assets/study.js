// The study's per-condition, per-round table and success rate by round per condition.

import { api } from "./app.js";
import { h, s, put, table, pct, num } from "./ui.js";

export async function show(view) {
  const { rounds } = await api("GET", "/v1/study/rounds");
  const stat = (x) => x.mean == null ? "—" : `${num(x.mean, 0)} ± ${num(x.std, 0)} (n ${x.n})`;
  put(view,
    h("h1", {}, "Study rounds"),
    rounds.length ? [
      h("section", { "aria-labelledby": "chart-title" },
        h("h2", { id: "chart-title" }, "Success rate by round"), chart(rounds)),
      h("section", { "aria-labelledby": "table-title" },
        h("h2", { id: "table-title" }, "Per condition and round"),
        table(null, ["condition", "round", "n", "success", "time elapsed", "rocks left", "victim harm"],
          rounds.map((r) => [r.condition, String(r.round), String(r.n), pct(r.success_rate),
            stat(r.time_elapsed), stat(r.remaining_rocks), stat(r.victim_harm)]), [1, 2, 3])),
    ] : h("p", { class: "note" }, "No study rounds imported (cpmem import-outcomes, or POST /v1/import-outcomes)."));
}

const COLORS = ["#0b5cad", "#c2410c", "#15803d", "#7e22ce", "#a16207", "#be123c"];

function chart(rounds) {
  const conditions = [...new Set(rounds.map((r) => r.condition))];
  const maxRound = Math.max(...rounds.map((r) => r.round));
  const W = 640, H = 320, L = 56, R = 130, T = 16, B = 44;
  const x = (round) => L + ((round - 1) / Math.max(1, maxRound - 1)) * (W - L - R);
  const y = (rate) => T + (1 - rate) * (H - T - B);
  const parts = [];
  for (let t = 0; t <= 1.0001; t += 0.25) {
    parts.push(s("line", { x1: L, x2: W - R, y1: y(t), y2: y(t), class: "gridline" }),
      s("text", { x: L - 6, y: y(t) + 4, "text-anchor": "end" }, `${Math.round(t * 100)}%`));
  }
  for (let r = 1; r <= maxRound; r++) {
    parts.push(s("text", { x: x(r), y: H - B + 16, "text-anchor": "middle" }, String(r)));
  }
  parts.push(s("line", { x1: L, x2: L, y1: T, y2: H - B, class: "axis" }),
    s("line", { x1: L, x2: W - R, y1: H - B, y2: H - B, class: "axis" }),
    s("text", { x: (L + W - R) / 2, y: H - 6, "text-anchor": "middle" }, "round"),
    s("text", { x: 14, y: (T + H - B) / 2, "text-anchor": "middle", transform: `rotate(-90 14 ${(T + H - B) / 2})` },
      "success rate"));
  conditions.forEach((c, i) => {
    const color = COLORS[i % COLORS.length];
    const points = rounds.filter((r) => r.condition === c && r.success_rate != null)
      .sort((a, b) => a.round - b.round);
    parts.push(s("polyline", { points: points.map((p) => `${x(p.round)},${y(p.success_rate)}`).join(" "),
      fill: "none", stroke: color, "stroke-width": 2 }));
    for (const p of points) {
      parts.push(s("circle", { cx: x(p.round), cy: y(p.success_rate), r: 3.5, fill: color },
        s("title", {}, `${c}, round ${p.round}: ${pct(p.success_rate)} of ${p.n}`)));
    }
    parts.push(s("rect", { x: W - R + 14, y: T + i * 20, width: 12, height: 12, fill: color }),
      s("text", { x: W - R + 32, y: T + i * 20 + 10 }, c));
  });
  return s("svg", { class: "chart", viewBox: `0 0 ${W} ${H}`, role: "img", "aria-labelledby": "study-chart-title" },
    s("title", { id: "study-chart-title" }, "Success rate by round, one line per condition"), parts);
}
