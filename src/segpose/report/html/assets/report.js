/* segpose report page: tables, filters and per-trial plots from the embedded JSON.
 * Everything runs offline: the data are in <script id="segpose-data">, the charts are
 * plotly.js (inlined once before this script). No request leaves the page. */
"use strict";
(function () {
  const DATA = JSON.parse(document.getElementById("segpose-data").textContent);
  const PAGE = 100; // rows shown per table before "show more"

  // The page-wide filters. A table is filtered by each filter whose column it has; the
  // prefilter and estimator also match a "method" column (prefilter/estimator).
  const FILTERS = [
    { key: "segment", label: "Segment type", cols: ["segment_type", "segment"] },
    { key: "lab", label: "Lab", cols: ["lab"] },
    { key: "task", label: "Task", cols: ["task"] },
    { key: "trial", label: "Trial", cols: ["trial", "trial_id"] },
    { key: "cluster", label: "Cluster", cols: ["cluster"] },
    { key: "prefilter", label: "Prefilter", cols: ["prefilter"], part: 0 },
    { key: "estimator", label: "Estimator", cols: ["estimator"], part: 1 },
    { key: "reading", label: "Reading", cols: ["reading", "analysis"] },
  ];
  const state = { filters: {}, sort: {}, shown: {}, search: {} };

  function el(tag, attrs, children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "text") e.textContent = v;
      else if (k === "cls") e.className = v;
      else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
      else e.setAttribute(k, v);
    }
    for (const c of children || []) if (c) e.appendChild(c);
    return e;
  }

  // ---------- filters ----------
  function filterColumn(table, f) {
    for (const c of f.cols) {
      const i = table.columns.indexOf(c);
      if (i >= 0) return { i: i, part: null };
    }
    if (f.part !== undefined) {
      const i = table.columns.indexOf("method");
      if (i >= 0) return { i: i, part: f.part };
    }
    return null;
  }
  function cellValue(row, where) {
    const v = row[where.i];
    if (where.part === null) return v;
    const cut = v.lastIndexOf("/");
    if (cut < 0) return where.part === 1 ? v : "";
    return where.part === 0 ? v.slice(0, cut) : v.slice(cut + 1);
  }
  function buildFilters() {
    const bar = document.getElementById("filters");
    for (const f of FILTERS) {
      const values = new Set();
      for (const t of DATA.tables) {
        const w = filterColumn(t, f);
        if (w) for (const r of t.rows) if (cellValue(r, w) !== "") values.add(cellValue(r, w));
      }
      for (const u of DATA.series.units) if (u[f.key]) values.add(String(u[f.key]));
      if (values.size < 2) continue;
      const sel = el("select", { id: "filter-" + f.key, "data-filter": f.key });
      sel.appendChild(el("option", { value: "", text: "all" }));
      for (const v of [...values].sort()) sel.appendChild(el("option", { value: v, text: v }));
      sel.addEventListener("change", () => {
        state.filters[f.key] = sel.value;
        renderAllTables();
        refreshTrialChoices();
        saveView();
      });
      bar.appendChild(el("label", {}, [document.createTextNode(f.label + " "), sel]));
    }
  }
  function rowPasses(table, row) {
    for (const f of FILTERS) {
      const want = state.filters[f.key];
      if (!want) continue;
      const w = filterColumn(table, f);
      if (w && cellValue(row, w) !== want) return false;
    }
    const q = (state.search[table.name] || "").toLowerCase();
    return !q || row.some((v) => v.toLowerCase().includes(q));
  }

  // ---------- tables ----------
  function asNumber(v) {
    if (v === "" || v === null) return NaN;
    const x = Number(v);
    return Number.isFinite(x) ? x : NaN;
  }
  function compare(a, b) {
    const x = asNumber(a), y = asNumber(b);
    if (!isNaN(x) && !isNaN(y)) return x - y;
    if (!isNaN(x)) return -1;
    if (!isNaN(y)) return 1;
    return a < b ? -1 : a > b ? 1 : 0;
  }
  function toCsv(table, rows) {
    const q = (v) => (/[",\n\r]/.test(v) ? '"' + v.replace(/"/g, '""') + '"' : v);
    return [table.columns, ...rows].map((r) => r.map(q).join(",")).join("\n") + "\n";
  }
  function download(name, text) {
    const a = el("a", {
      href: "data:text/csv;charset=utf-8," + encodeURIComponent(text),
      download: name,
    });
    document.body.appendChild(a);
    a.click();
    a.remove();
  }
  function copyText(text, button) {
    const label = button.textContent;
    const done = () => {
      button.textContent = "copied";
      setTimeout(() => (button.textContent = label), 1500);
    };
    const fallback = () => {
      const ta = el("textarea", {});
      ta.value = text;
      document.body.appendChild(ta);
      ta.select();
      document.execCommand("copy");
      ta.remove();
      done();
    };
    if (navigator.clipboard && window.isSecureContext)
      navigator.clipboard.writeText(text).then(done, fallback);
    else fallback();
  }
  function verdictClass(v) {
    return "verdict verdict-" + v.replace(/[^a-z]/gi, "").toLowerCase();
  }
  function renderTable(table) {
    const box = document.getElementById("table-" + table.name);
    const body = box.querySelector("tbody");
    let rows = table.rows.filter((r) => rowPasses(table, r));
    const s = state.sort[table.name];
    if (s) {
      rows = rows.slice().sort((a, b) => s.dir * compare(a[s.col], b[s.col]));
    }
    table.visible = rows;
    const limit = state.shown[table.name] || PAGE;
    const vcol = table.columns.indexOf("verdict");
    const frag = document.createDocumentFragment();
    for (const r of rows.slice(0, limit)) {
      const tr = el("tr", {});
      r.forEach((v, j) => {
        const td = el("td", { text: v });
        if (j === vcol && v) td.className = verdictClass(v);
        if (!isNaN(asNumber(v))) td.classList.add("num");
        tr.appendChild(td);
      });
      frag.appendChild(tr);
    }
    body.replaceChildren(frag);
    box.querySelector(".count").textContent =
      rows.length + " of " + table.rows.length + " rows" +
      (rows.length > limit ? " (first " + limit + " shown)" : "");
    box.querySelector(".more").hidden = rows.length <= limit;
    box.querySelectorAll("th").forEach((th, j) => {
      th.classList.toggle("asc", !!s && s.col === j && s.dir > 0);
      th.classList.toggle("desc", !!s && s.col === j && s.dir < 0);
    });
  }
  function renderAllTables() {
    for (const t of DATA.tables) renderTable(t);
  }
  function tableBox(table) {
    const head = el("tr", {});
    table.columns.forEach((c, j) => {
      head.appendChild(
        el("th", {
          text: (DATA.labels && DATA.labels[c]) || c,
          title: c + " (click to sort)",
          onclick: () => {
            const s = state.sort[table.name];
            state.sort[table.name] = { col: j, dir: s && s.col === j ? -s.dir : 1 };
            renderTable(table);
          },
        })
      );
    });
    const tools = el("div", { cls: "tools" }, [
      el("input", {
        type: "search",
        placeholder: "search rows",
        oninput: (ev) => {
          state.search[table.name] = ev.target.value;
          renderTable(table);
        },
      }),
      el("button", {
        text: "download CSV",
        onclick: () => download(table.file, toCsv(table, table.visible || table.rows)),
        title: "the rows shown (filters applied)",
      }),
      table.latex
        ? el("button", { text: "copy as LaTeX", onclick: (ev) => copyText(table.latex, ev.target) })
        : null,
      el("span", { cls: "count" }),
    ]);
    const legend = table.columns.includes("verdict") ? verdictLegend() : null;
    return el("section", { id: "table-" + table.name, cls: "table", "data-table": table.name }, [
      el("h3", { text: table.title }),
      table.caption ? el("p", { cls: "caption", text: table.caption }) : null,
      legend,
      tools,
      el("div", { cls: "scroll" }, [el("table", {}, [el("thead", {}, [head]), el("tbody", {})])]),
      el("button", {
        cls: "more",
        text: "show more rows",
        onclick: () => {
          state.shown[table.name] = (state.shown[table.name] || PAGE) + 5 * PAGE;
          renderTable(table);
        },
      }),
    ]);
  }
  function verdictLegend() {
    const box = el("div", { cls: "legend" }, [el("span", { text: "verdict: " })]);
    for (const [v, what] of Object.entries(DATA.verdicts))
      box.appendChild(el("span", { cls: verdictClass(v), text: v, title: what }));
    return box;
  }
  function buildTables() {
    const groups = {};
    for (const t of DATA.tables) (groups[t.group] = groups[t.group] || []).push(t);
    for (const [group, tables] of Object.entries(groups)) {
      const host = document.getElementById("group-" + group) || document.getElementById("group-other");
      for (const t of tables) host.appendChild(tableBox(t));
    }
    renderAllTables();
  }

  // ---------- per-trial plots ----------
  function unitPasses(u) {
    for (const f of FILTERS) {
      const want = state.filters[f.key];
      if (want && u[f.key] !== undefined && String(u[f.key]) !== want) return false;
      if (want && f.part !== undefined && u.methods && !Object.keys(u.methods).some(
        (m) => cellValue([m], { i: 0, part: f.part }) === want)) return false;
    }
    return true;
  }
  function refreshTrialChoices() {
    const sel = document.getElementById("trial-choice");
    if (!sel || !trialsShown) return;
    const keep = sel.value;
    sel.replaceChildren();
    DATA.series.units.forEach((u, i) => {
      if (unitPasses(u)) sel.appendChild(el("option", { value: String(i), text: u.title }));
    });
    if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
    if (state.trial) {  // a saved view's trial, once
      const hit = [...sel.options].find((o) => o.text === state.trial);
      if (hit) sel.value = hit.value;
      state.trial = "";
    }
    drawTrial();
  }

  // ---------- saved views: the filters and the trial in the address ----------
  // #view:segment=thigh&prefilter=none&trial=<title>: a link that opens the page as it was
  // left (a fragment: nothing is requested, and the file stays one file). The section
  // links of the menu (#leaderboard, ...) are not views and leave the filters as they are.
  const VIEW = "#view:";
  function viewFromHash() {
    if (!location.hash.startsWith(VIEW)) return null;
    const view = {};
    for (const part of location.hash.slice(VIEW.length).split("&")) {
      const i = part.indexOf("=");
      if (i > 0) view[decodeURIComponent(part.slice(0, i))] = decodeURIComponent(part.slice(i + 1));
    }
    return view;
  }
  function viewHash() {
    const enc = encodeURIComponent;
    const parts = [];
    for (const f of FILTERS) if (state.filters[f.key]) parts.push(enc(f.key) + "=" + enc(state.filters[f.key]));
    const t = document.getElementById("trial-choice");
    if (t && trialsShown && t.selectedOptions.length) parts.push("trial=" + enc(t.selectedOptions[0].text));
    return VIEW + parts.join("&");
  }
  let savedHash = "";
  function saveView() {
    savedHash = viewHash();
    location.replace(savedHash);  // the current history entry, not a new one
  }
  function applyView(view) {
    for (const f of FILTERS) {
      const sel = document.getElementById("filter-" + f.key);
      if (!sel) continue;
      const want = view[f.key] || "";
      sel.value = [...sel.options].some((o) => o.value === want) ? want : "";
      state.filters[f.key] = sel.value;
    }
    state.trial = view.trial || "";
  }
  function buildViews() {
    const bar = document.getElementById("filters");
    const button = el("button", { type: "button", id: "copy-view", text: "Copy a link to this view" });
    button.addEventListener("click", () => copyText(location.href.split("#")[0] + viewHash(), button));
    bar.appendChild(button);
    const view = viewFromHash();
    if (view) applyView(view);
    window.addEventListener("hashchange", () => {
      const again = viewFromHash();
      if (!again || location.hash === savedHash) return;  // a section link, or our own
      applyView(again);
      renderAllTables();
      refreshTrialChoices();
    });
  }
  // an array of the pool: int16 codes of lo + (code + 32767) * step, -32768 = NaN (a gap);
  // decoded when its trial is first drawn (segpose.report.html.series.encode)
  const decoded = {};
  function decode(ref) {
    if (ref === null || ref === undefined) return null;
    if (decoded[ref]) return decoded[ref];
    const a = DATA.series.arrays[ref];
    const bin = atob(a.b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const view = new DataView(bytes.buffer);
    const out = new Array(bytes.length / 2);
    for (let i = 0; i < out.length; i++) {
      const c = view.getInt16(2 * i, true);
      out[i] = c === -32768 ? null : a.lo + (c + 32767) * a.step;
    }
    decoded[ref] = out;
    return out;
  }
  function plot(id, title, traces, xlab, ylab) {
    const host = document.getElementById(id);
    if (!traces.length) {
      host.hidden = true;
      Plotly.purge(host);
      return;
    }
    host.hidden = false;
    Plotly.react(host, traces, {
      title: { text: title, font: { size: 14 } },
      xaxis: { title: { text: xlab } },
      yaxis: { title: { text: ylab } },
      margin: { t: 40, r: 10, b: 45, l: 60 },
      font: { size: 11 },
      legend: { font: { size: 10 } },
      hovermode: "x unified",
    }, { displaylogo: false, responsive: true });
  }
  function lines(u, column) {
    const t = decode(u.time);
    const out = [];
    for (const [m, cols] of Object.entries(u.methods)) {
      const y = decode(cols[column]);
      if (y) out.push({ x: t, y: y, name: m, hovertext: DATA.methodLabels[m] || m, mode: "lines", type: "scatter" });
    }
    return out;
  }
  function drawTrial() {
    const sel = document.getElementById("trial-choice");
    const u = sel && sel.value !== "" ? DATA.series.units[Number(sel.value)] : null;
    const ids = ["plot-orientation", "plot-position", "plot-angle", "plot-epct", "plot-backbone", "plot-joints"];
    if (!u) {
      ids.forEach((id) => plot(id, "", []));
      return;
    }
    plot("plot-orientation", "Orientation error, " + u.title, lines(u, "orientation_err_deg"), "time (s)", "orientation error (deg)");
    plot("plot-position", "Position error, " + u.title, lines(u, "position_err_mm"), "time (s)", "position error (mm)");
    const angle = lines(u, "est_deg");
    if (angle.length && u.true_deg !== undefined)
      angle.unshift({ x: decode(u.time), y: decode(u.true_deg), name: "truth", mode: "lines", line: { color: "black", width: 3 } });
    plot("plot-angle", "Angle, " + u.title, angle, "time (s)", "θ (deg)");
    const epct = [], bb = [];
    const kinds = (a) => [...a.kind].map((k) => (k === "M" ? "maximum" : "minimum"));
    for (const [m, a] of Object.entries(u.apexes || {})) {
      const name = m;
      epct.push({ x: decode(a.t_true_s), y: decode(a.e_pct), name: name, mode: "markers", type: "scatter", text: kinds(a) });
      bb.push({ x: decode(a.f_est_hz), y: decode(a.theta_est_abs_deg), name: name, mode: "markers", type: "scatter", text: kinds(a) });
    }
    const first = Object.values(u.apexes || {})[0];
    if (first) bb.unshift({ x: decode(first.f_true_hz), y: decode(first.theta_true_abs_deg), name: "truth", mode: "markers", text: kinds(first), marker: { color: "black", symbol: "circle-open" } });
    plot("plot-epct", "E% per apex (eq. 9), " + u.title, epct, "time of the true apex (s)", "E (%)");
    plot("plot-backbone", "Frequency backbone, " + u.title, bb, "instantaneous frequency (Hz)", "|θ| at the apex (deg)");
    const joints = [];
    for (const j of u.joints || []) {
      joints.push({ x: decode(u.time), y: decode(j.true), name: j.angle + " truth", mode: "lines", line: { color: "black", dash: "dot" } });
      for (const [m, ref] of Object.entries(j.est))
        joints.push({ x: decode(u.time), y: decode(ref), name: j.angle + " " + m, mode: "lines" });
    }
    plot("plot-joints", "Joint angles against the reference, " + u.title, joints, "time (s)", "angle (deg)");
  }
  // plotly.js (inlined, not executed: evaluating its 4.8 MB takes ~0.5-1.5 s) is run the
  // first time a plot is drawn, so that the tables answer at once. Same text, same effect
  // as a <script> of it: a global (indirect) eval.
  function loadPlotly() {
    if (window.Plotly) return;
    performance.mark("segpose-plotly-start");
    (0, eval)(document.getElementById("plotly-src").textContent);
    performance.mark("segpose-plotly-done");
  }

  // The plots are drawn when their section first comes near the screen (plotly lays out six
  // charts of every method in ~1 s): the page is interactive before that.
  let trialsShown = false;
  function buildTrials() {
    const sel = document.getElementById("trial-choice");
    if (!sel) return;
    sel.addEventListener("change", () => { drawTrial(); saveView(); });
    const section = document.getElementById("trials");
    const start = () => {
      if (trialsShown) return;
      trialsShown = true;
      loadPlotly();
      refreshTrialChoices();
      section.dataset.drawn = "1";
    };
    if ("IntersectionObserver" in window) {
      const io = new IntersectionObserver((entries) => {
        if (entries.some((e) => e.isIntersecting)) { io.disconnect(); start(); }
      }, { rootMargin: "200px" });
      io.observe(section);
    } else start();
  }

  // ---------- static figures: decoded when scrolled to ----------
  function buildFigures() {
    const host = document.getElementById("figures-list");
    for (const f of DATA.figures) {
      const img = el("img", { alt: f.name, loading: "lazy", "data-src": "data:image/png;base64," + f.png });
      host.appendChild(el("figure", {}, [img, el("figcaption", { text: f.name + ": " + f.caption })]));
    }
    const show = (img) => { img.src = img.dataset.src; };
    if ("IntersectionObserver" in window) {
      const io = new IntersectionObserver((entries) => {
        for (const e of entries) if (e.isIntersecting) { show(e.target); io.unobserve(e.target); }
      }, { rootMargin: "400px" });
      host.querySelectorAll("img").forEach((i) => io.observe(i));
    } else host.querySelectorAll("img").forEach(show);
  }

  performance.mark("segpose-start");
  buildFilters();
  buildViews();
  performance.mark("segpose-filters");
  buildTables();
  performance.mark("segpose-tables");
  buildTrials();
  buildFigures();
  performance.mark("segpose-figures");
  // open-to-interactive, ms since navigation start (benchmarks/bench_report_html.py)
  window.segposeReadyMs = performance.now();
  document.body.dataset.ready = "1";
})();
