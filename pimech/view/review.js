/* The pimech review page: one model per article; a person picks a group, then saves the choices. */
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("pimech-data").textContent);
  const chosen = {};  // key -> {group, symmetries}: only what a person clicked

  function decode(b64, Type) {
    if (b64 === null || b64 === undefined) return null;
    const raw = atob(b64);
    const bytes = new Uint8Array(raw.length);
    for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  function columns(flat) {
    const n = flat.length / 3, x = new Array(n), y = new Array(n), z = new Array(n);
    for (let i = 0; i < n; i++) { x[i] = flat[3 * i]; y[i] = flat[3 * i + 1]; z[i] = flat[3 * i + 2]; }
    return { x: x, y: y, z: z };
  }

  function pct(x, digits) { return (100 * x).toFixed(digits === undefined ? 1 : digits) + " %"; }

  function traces(model, choice) {
    const v = columns(decode(model.vertices, Float32Array));
    const faces = decode(model.faces, Int32Array);
    const deviation = Array.from(decode(choice.deviation, Float32Array), function (d) { return 100 * d; });
    const colour = { colorscale: [[0, "#d9dde2"], [0.15, "#fdd49e"], [0.5, "#f16913"], [1, "#7f2704"]], cmin: 0,
      cmax: Math.max(4, Math.max.apply(null, deviation.concat([0]))),
      colorbar: { title: { text: "% of D" }, thickness: 12, len: 0.7 } };
    const out = [];
    if (faces) {
      const n = faces.length / 3, i = new Array(n), j = new Array(n), k = new Array(n);
      for (let f = 0; f < n; f++) { i[f] = faces[3 * f]; j[f] = faces[3 * f + 1]; k[f] = faces[3 * f + 2]; }
      out.push(Object.assign({ type: "mesh3d", x: v.x, y: v.y, z: v.z, i: i, j: j, k: k, intensity: deviation,
        flatshading: true, name: "model", hovertemplate: "%{intensity:.2f} % of D<extra>model</extra>" }, colour));
      if (choice.moved) {
        const m = columns(decode(choice.moved, Float32Array));
        out.push({ type: "mesh3d", x: m.x, y: m.y, z: m.z, i: i, j: j, k: k, color: "#4a78c2", opacity: 0.18,
          name: "moved copy", hoverinfo: "skip" });
      }
    } else {
      out.push({ type: "scatter3d", mode: "markers", x: v.x, y: v.y, z: v.z, name: "model",
        marker: Object.assign({ size: 2, color: deviation }, colour) });
      if (choice.moved) {
        const m = columns(decode(choice.moved, Float32Array));
        out.push({ type: "scatter3d", mode: "markers", x: m.x, y: m.y, z: m.z, name: "moved copy",
          marker: { size: 1.5, color: "#4a78c2", opacity: 0.3 }, hoverinfo: "skip" });
      }
    }
    return out;
  }

  function stats(table, model, choice) {
    table.innerHTML = "";
    const roles = { reported: " (reported)", published: " (published)" };
    const rows = [["group", choice.group + (roles[choice.kind] || " (alternative)")],
      ["why", choice.reason || ""]];
    if (choice.margin !== undefined) rows.push(["margin", choice.margin.toFixed(2)]);
    if (choice.outside !== undefined) rows.push(["surface beyond the tolerance", pct(choice.outside)]);
    if (choice.depth !== undefined) rows.push(["deepest deviations (99th percentile)", pct(choice.depth) + " of D"]);
    rows.push(["mean deviation of the moved copy", pct(choice.mean, 2) + " of D"]);
    rows.push(["source", model.source]);
    pimechView.fillTable(table, rows);
  }

  function article(model, n) {
    const el = document.createElement("article");
    el.className = model.review ? "flagged" : "";
    el.setAttribute("data-object-id", model.object_id);
    el.setAttribute("data-key", model.key);
    const view = document.createElement("div");
    view.className = "view";
    view.id = "view-" + n;
    const side = document.createElement("div");
    side.innerHTML = "<h2></h2><div class='id'></div><p class='reason'></p><div class='choices'></div>" +
      "<table></table><p class='hint'>Colour: how far the copy moved by the chosen group lands from the surface " +
      "(% of the diameter) — what that group calls details. Blue: the moved copy.</p>";
    side.querySelector("h2").textContent = model.name + ": " + model.group + (model.review ? " — review" : "");
    side.querySelector(".id").textContent = model.object_id + " · key " + model.key;
    side.querySelector(".reason").textContent = model.reason;
    const buttons = side.querySelector(".choices");
    const table = side.querySelector("table");
    model.choices.forEach(function (choice) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = choice.group + (choice.kind === "published" ? " (published)" : "");
      b.setAttribute("data-group", choice.group);
      b.setAttribute("aria-pressed", choice.kind === "reported" ? "true" : "false");
      b.addEventListener("click", function () {
        buttons.querySelectorAll("button").forEach(function (o) { o.setAttribute("aria-pressed", "false"); });
        b.setAttribute("aria-pressed", "true");
        chosen[model.key] = { group: choice.group, symmetries: choice.symmetries };
        el.setAttribute("data-chosen", choice.group);
        stats(table, model, choice);
        Plotly.react(view, traces(model, choice), view.layout);
      });
      buttons.appendChild(b);
    });
    el.appendChild(view);
    el.appendChild(side);
    const first = model.choices[model.choices.length > 1 ? 1 : 0];  // the alternative shows what is at stake
    stats(table, model, first);
    buttons.querySelectorAll("button")[model.choices.indexOf(first)].setAttribute("data-shown", "true");
    return { el: el, view: view, first: first };
  }

  function save() {
    const out = {};
    Object.keys(chosen).sort().forEach(function (key) {
      const s = chosen[key].symmetries;
      out[key] = { symmetries_discrete: s.symmetries_discrete || [], symmetries_continuous: s.symmetries_continuous || [] };
    });
    const blob = new Blob([JSON.stringify(out, null, 2) + "\n"], { type: "application/json" });
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "symmetry_overrides.json";
    document.body.appendChild(a);
    a.click();
    setTimeout(function () { URL.revokeObjectURL(a.href); a.remove(); }, 0);
  }

  const list = document.getElementById("models");
  const flagged = data.models.filter(function (m) { return m.review; }).length;
  document.getElementById("counts").textContent = data.summary || (flagged + " of " + data.models.length +
    " models flagged: a decision that changes the group is a close call. The reported group is the conservative one.");
  document.getElementById("save-overrides").addEventListener("click", save);
  const drawn = data.models.map(function (model, n) {
    const a = article(model, n);
    list.appendChild(a.el);
    const layout = { margin: { l: 0, r: 0, t: 0, b: 0 }, showlegend: false, paper_bgcolor: "#fff", scene: { aspectmode: "data" } };
    return Plotly.newPlot(a.view, traces(model, a.first), layout, { responsive: true, displaylogo: false });
  });
  Promise.all(drawn).then(function () {
    document.body.setAttribute("data-ready", "true");
  }).catch(function (err) {
    document.body.setAttribute("data-ready", "error");
    document.getElementById("counts").textContent = "The page could not be drawn: " + err.message;
  });
})();
