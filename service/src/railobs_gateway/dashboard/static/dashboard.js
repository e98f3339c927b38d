// The railobs dashboard page: a panel per gateway, live plots (uPlot) and every estimate's
// latest value as text (data-key, data-observer, data-estimate, data-valid), from the
// server's WebSocket (railobs_gateway/dashboard/server.py describes its messages).
"use strict";
(() => {
  const COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    "#e377c2", "#17becf"];
  const PLOT_HEIGHT_PX = 170;
  const STRIPE_PX = 2;
  const RECONNECT_S = 1;

  // What a test (or a curious user, in the console) can read of the page's own view.
  const stats = { connected: false, hello: null, frames: 0, maxPointsPerSecond: 0,
    browserDrops: 0 };
  window.railobsDashboard = stats;
  const perSecond = new Map(); // series -> [second of the server's clock, points in it]
  const panels = new Map(); // gateway base -> panel
  let redrawPending = false;

  function element(tag, attributes = {}, text = "") {
    const made = document.createElement(tag);
    for (const [name, value] of Object.entries(attributes)) made.setAttribute(name, value);
    if (text) made.textContent = text;
    return made;
  }

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/ws`);
    socket.binaryType = "arraybuffer";
    const decoder = new TextDecoder();
    socket.onopen = () => connected(true);
    socket.onmessage = (event) => handle(JSON.parse(decoder.decode(event.data)));
    socket.onclose = () => {
      connected(false);
      setTimeout(connect, RECONNECT_S * 1000);
    };
  }

  function connected(yes) {
    stats.connected = yes;
    const mark = document.getElementById("connection");
    mark.dataset.connected = String(yes);
    mark.textContent = yes ? "connected" : "not connected to the dashboard server: retrying…";
  }

  function handle(message) {
    if (message.type === "hello") {
      stats.hello = message;
      return;
    }
    if (message.type === "history") {
      for (const panel of panels.values()) panel.section.remove();
      panels.clear();
    } else {
      stats.frames += 1;
      stats.browserDrops = message.browser_drops;
    }
    for (const [base, entry] of Object.entries(message.gateways)) {
      update(base, entry, message.type === "history", message.slot);
    }
    document.getElementById("counts").textContent =
      `samples ${message.taken}, malformed ${message.malformed}, foreign ${message.foreign}, ` +
      `over the limits ${message.over_limits}, frames dropped for slow browsers ` +
      `${message.browser_drops ?? 0}`;
    if (!redrawPending) {
      redrawPending = true;
      requestAnimationFrame(redraw);
    }
  }

  function update(base, entry, isHistory, slot) {
    const panel = panels.get(base) || newPanel(base);
    panel.section.dataset.state = entry.state;
    panel.mark.dataset.state = entry.state;
    panel.mark.textContent = {
      live: "LIVE",
      gone: "GONE: its liveliness token went away",
      foreign: "FOREIGN: no liveliness token, not a gateway",
    }[entry.state];
    panel.age.textContent = entry.age_s === null ? "" :
      `last sample ${entry.age_s.toFixed(1)} s ago` +
      (entry.foreign_samples ? `, ${entry.foreign_samples} foreign samples` : "");
    panel.lost.textContent = `lost ${entry.lost}`;
    panel.lost.dataset.lost = String(entry.lost);
    panel.lost.dataset.alarm = String(entry.lost > 0);
    if (entry.status) showStatus(panel, entry.status);
    for (const [name, observer] of Object.entries(entry.observers || {})) {
      const view = panel.observers.get(name) || newObserver(panel, base, name, observer);
      if (isHistory) {
        const first = Object.values(observer.points)[0] || [];
        for (let k = 0; k < first.length; k += 1) {
          const point = {};
          for (const [estimate, points] of Object.entries(observer.points)) {
            point[estimate] = points[k];
          }
          push(view, point);
        }
      } else {
        push(view, observer.points);
        count(`${base}|${name}`, slot);
      }
      showLatest(view, observer);
    }
  }

  // The most points any estimate got in one second of the server's slots.
  function count(series, slot) {
    const second = Math.floor(slot * stats.hello.interval_s + 1e-9);
    const seen = perSecond.get(series);
    const points = seen && seen[0] === second ? seen[1] + 1 : 1;
    perSecond.set(series, [second, points]);
    stats.maxPointsPerSecond = Math.max(stats.maxPointsPerSecond, points);
  }

  function newPanel(base) {
    document.getElementById("waiting")?.remove();
    const section = element("section", { class: "gateway", "data-key": base });
    const head = element("div", { class: "head" });
    const mark = element("span", { class: "mark", role: "status" });
    const age = element("span", { class: "age" });
    const lost = element("span", { class: "lost", title: "samples missing from its sequence numbers" });
    head.append(element("h2", {}, base), mark, age, lost);
    const status = element("div", { class: "status" });
    section.append(head, status);
    const main = document.getElementById("gateways");
    const after = [...panels.keys()].sort().find((other) => other > base);
    main.insertBefore(section, after ? panels.get(after).section : null);
    const panel = { section, mark, age, lost, status, observers: new Map() };
    panels.set(base, panel);
    return panel;
  }

  function showStatus(panel, status) {
    const counters = status.counters;
    const rejected = Object.entries(counters.rejected).filter(([, n]) => n > 0)
      .map(([reason, n]) => `${reason} ${n}`).join(", ") || "none";
    const items = [
      ["primary", `primary (CAN Mode) ${status.primary}; observers ${status.observers.join(", ")}`,
        false],
      ["stale", `stale inputs: ${status.stale_inputs.join(", ") || "none"}`,
        status.stale_inputs.length > 0],
      ["implausible", `implausible inputs: ${status.implausible_inputs.join(", ") || "none"}`,
        status.implausible_inputs.length > 0],
      ["conflicts", `conflicting senders: ${status.input_conflicts.join(", ") || "none"}` +
        (status.foreign_sender ? "; another node on our outputs" : ""),
        status.input_conflicts.length > 0 || status.foreign_sender],
      ["frames", `frames received ${counters.received}, used ${counters.used}, commands ` +
        `${counters.commands}, ignored ${counters.ignored}; rejected: ${rejected}`,
        rejected !== "none"],
      ["loop", `loop ${status.loop.rate_hz} Hz: overruns ${status.loop.overruns} of ` +
        `${counters.ticks} ticks, last lateness ${status.loop.last_lateness_us.toFixed(0)} µs` +
        (status.kernel_drops ? "; the kernel dropped frames" : ""), status.kernel_drops],
      ["published", `published: CAN ${counters.can_published} (late ${counters.can_late}, ` +
        `dropped ${counters.can_dropped}, refused ${counters.can_send_failures}), Zenoh ` +
        `${counters.zenoh_published} (dropped ${counters.zenoh_dropped})`, false],
    ];
    panel.status.replaceChildren(...items.map(([kind, text, alarm]) =>
      element("span", { class: kind, "data-alarm": String(alarm) }, text)));
    panel.status.querySelector(".stale").dataset.stale = status.stale_inputs.join(",");
  }

  function newObserver(panel, base, name, observer) {
    const names = Object.keys(observer.points);
    const box = element("div", { class: "observer", "data-observer": name });
    const table = element("table", { class: "estimates" });
    const cells = new Map();
    const colour = new Map();
    const families = familiesOf(names);
    for (const [, members] of families) {
      members.forEach((n, k) => colour.set(n, COLOURS[k % COLOURS.length]));
    }
    table.append(element("caption", {}, `${name}: latest, ±2σ`));
    for (const estimate of names) {
      const row = element("tr");
      const label = element("th");
      const swatch = element("span", { class: "swatch" });
      swatch.style.background = colour.get(estimate) || "transparent";
      label.append(swatch, estimate);
      const value = element("td", { class: "value", "data-key": base, "data-observer": name,
        "data-estimate": estimate, "data-valid": "false" }, "–");
      const sigma = element("td", { class: "sigma" });
      row.append(label, value, sigma, element("td", {}, observer.units[estimate] || ""));
      table.append(row);
      cells.set(estimate, { value, sigma });
    }
    const plots = element("div", { class: "plots" });
    const view = { names, t: [], series: new Map(), plots: [], cells, windowS: 0 };
    for (const estimate of names) view.series.set(estimate, { v: [], lo: [], hi: [], bad: [] });
    for (const [title, members] of families) {
      view.plots.push(newPlot(plots, title, members, colour, view));
    }
    box.append(element("h3", {}, name), plots, table);
    panel.section.append(box);
    panel.observers.set(name, view);
    return view;
  }

  // The families of estimates, a plot each, as the server defines them (railobs.families):
  // every estimate in the first family that holds it, one no family holds in a plot of its own.
  function familiesOf(names) {
    const placed = new Set();
    const drawn = [];
    for (const family of stats.hello.families) {
      const members = names.filter((n) => !placed.has(n) &&
        (family.prefixes.some((p) => n.startsWith(p)) ||
         family.suffixes.some((s) => n.endsWith(s))));
      members.forEach((n) => placed.add(n));
      if (members.length) drawn.push([family.title, members]);
    }
    return drawn.concat(names.filter((n) => !placed.has(n)).map((n) => [n, [n]]));
  }

  function isLowerBound(name) {
    return stats.hello.lower_bounds.some((prefix) => name.startsWith(prefix));
  }

  function newPlot(parent, title, members, colour, view) {
    const series = [{}];
    const bands = [];
    for (const estimate of members) {
      const stroke = colour.get(estimate);
      const base = series.length;
      series.push({ label: estimate, stroke, width: 1.5, spanGaps: false, points: { show: false },
        dash: isLowerBound(estimate) ? [5, 4] : undefined });
      series.push({ label: `${estimate} -2σ`, stroke: "transparent", points: { show: false } });
      series.push({ label: `${estimate} +2σ`, stroke: "transparent", points: { show: false } });
      bands.push({ series: [base + 2, base + 1], fill: `${stroke}2e` });
    }
    const holder = element("div", { class: "plot" });
    parent.append(holder);
    const options = {
      title, width: stats.hello ? stats.hello.window_points : 600, height: PLOT_HEIGHT_PX,
      legend: { show: false }, scales: { x: { time: false } }, series, bands,
      axes: [{ label: "gateway time, s", size: 34 },
        { size: 64, values: (u, ticks) => ticks.map((v) => String(+v.toPrecision(3))) }],
      hooks: { draw: [(u) => stripes(u, members, colour, view)] },
    };
    return { members, plot: new uPlot(options, [[]], holder) };
  }

  // Along the plot's bottom, a stripe in an estimate's colour where it was not valid.
  function stripes(u, members, colour, view) {
    const ctx = u.ctx;
    const bottom = u.bbox.top + u.bbox.height;
    const pixel = devicePixelRatio || 1;
    members.forEach((estimate, k) => {
      const bad = view.series.get(estimate).bad;
      ctx.fillStyle = colour.get(estimate);
      for (let j = 0; j < bad.length; j += 1) {
        if (!bad[j]) continue;
        const x0 = u.valToPos(view.t[j], "x", true);
        const x1 = j + 1 < view.t.length ? u.valToPos(view.t[j + 1], "x", true) : x0 + pixel;
        ctx.fillRect(x0, bottom - (k + 1) * STRIPE_PX * pixel, Math.max(x1 - x0, pixel),
          STRIPE_PX * pixel);
      }
    });
  }

  function push(view, points) {
    const anyPoint = Object.values(points)[0];
    if (!anyPoint) return;
    const t = anyPoint[0];
    if (view.t.length && t < view.t[view.t.length - 1]) { // a restarted gateway: a new run
      view.t.length = 0;
      for (const s of view.series.values()) s.v.length = s.lo.length = s.hi.length = s.bad.length = 0;
    }
    view.t.push(t);
    for (const [estimate, s] of view.series) {
      const point = points[estimate];
      const steady = point ? point[4] : false;
      const value = point && steady ? point[1] : null;
      const sigma = point ? point[2] : null;
      s.v.push(value);
      s.lo.push(value === null || sigma === null ? null : value - 2 * sigma);
      s.hi.push(value === null || sigma === null ? null : value + 2 * sigma);
      s.bad.push(!steady);
    }
    const windowS = stats.hello ? stats.hello.window_s : 30;
    let drop = 0;
    while (drop < view.t.length && view.t[drop] < t - windowS) drop += 1;
    if (drop) {
      view.t.splice(0, drop);
      for (const s of view.series.values()) {
        s.v.splice(0, drop); s.lo.splice(0, drop); s.hi.splice(0, drop); s.bad.splice(0, drop);
      }
    }
  }

  function showLatest(view, observer) {
    const shownAt = Date.now();
    for (const [estimate, { value, sigma }] of view.cells) {
      const points = observer.points[estimate];
      if (!points || !points.length) continue;
      const latest = Array.isArray(points[0]) ? points[points.length - 1] : points;
      const [, number, std, valid] = latest;
      value.textContent = valid && number !== null ? format(number) : "not valid";
      value.dataset.valid = String(Boolean(valid && number !== null));
      value.dataset.seq = String(observer.seq);
      value.dataset.shownAtMs = String(shownAt);
      sigma.textContent = std === null ? "σ unknown" : `±${format(2 * std)}`;
    }
  }

  function format(number) {
    return Math.abs(number) >= 1e5 || (number !== 0 && Math.abs(number) < 1e-3)
      ? number.toExponential(5) : number.toPrecision(6);
  }

  function redraw() {
    redrawPending = false;
    for (const panel of panels.values()) {
      for (const view of panel.observers.values()) {
        for (const { members, plot } of view.plots) {
          const data = [view.t];
          for (const estimate of members) {
            const s = view.series.get(estimate);
            data.push(s.v, s.lo, s.hi);
          }
          plot.setData(data);
        }
      }
    }
  }

  connect();
})();
