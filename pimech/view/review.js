/* The pimech review page: one model per article; a person picks a group, then saves the choices.
   Two states per model, drawn apart: the *chosen* group (a pressed button: what "Save choices" writes,
   the reported group until a person picks another) and the *shown* one (an outlined "show" button: the
   group whose moved copy and table are on screen; looking is not choosing).
   Keys: 1-9 pick a choice of the current model, n / p go to the next / previous flagged one. */
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("pimech-data").textContent);
  const chosen = {};  // key -> the choice "Save choices" writes: the reported one until a person picks another
  const decided = {};  // key -> true once a person picked (the counts)
  const LAYERS = { shape: "shape deviation", colour: "colour deviation", own: "own colours" };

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

  /* What colours the model: the shape deviation (% of D), the colour deviation (ΔE) or its own colours. */
  function painted(model, choice, layer) {
    if (layer === "own") {
      const rgb = decode(model.colours, Uint8Array), out = new Array(rgb.length / 3);
      for (let n = 0; n < out.length; n++) out[n] = "rgb(" + rgb[3 * n] + "," + rgb[3 * n + 1] + "," + rgb[3 * n + 2] + ")";
      return { vertexcolor: out, hovertemplate: "<extra>model</extra>" };
    }
    const colourLayer = layer === "colour";
    const values = Array.from(decode(colourLayer ? choice.colour_deviation : choice.deviation, Float32Array),
      function (d) { return colourLayer ? d : 100 * d; });
    const unit = colourLayer ? "ΔE" : "% of D";
    return { intensity: values, colorscale: [[0, "#d9dde2"], [0.15, "#fdd49e"], [0.5, "#f16913"], [1, "#7f2704"]],
      cmin: 0, cmax: Math.max(colourLayer ? 20 : 4, Math.max.apply(null, values.concat([0]))),
      colorbar: { title: { text: unit }, thickness: 12, len: 0.7 },
      hovertemplate: "%{intensity:.2f} " + unit + "<extra>model</extra>" };
  }

  function traces(model, choice, layer) {
    const v = columns(decode(model.vertices, Float32Array));
    const faces = decode(model.faces, Int32Array);
    const paint = painted(model, choice, layer);
    const colour = { colorscale: paint.colorscale, cmin: paint.cmin, cmax: paint.cmax, colorbar: paint.colorbar };
    const out = [];
    if (faces) {
      const n = faces.length / 3, i = new Array(n), j = new Array(n), k = new Array(n);
      for (let f = 0; f < n; f++) { i[f] = faces[3 * f]; j[f] = faces[3 * f + 1]; k[f] = faces[3 * f + 2]; }
      out.push(Object.assign({ type: "mesh3d", x: v.x, y: v.y, z: v.z, i: i, j: j, k: k, flatshading: true,
        name: "model" }, paint));
      if (choice.moved) {
        const m = columns(decode(choice.moved, Float32Array));
        out.push({ type: "mesh3d", x: m.x, y: m.y, z: m.z, i: i, j: j, k: k, color: "#4a78c2", opacity: 0.18,
          name: "moved copy", hoverinfo: "skip" });
      }
    } else {
      out.push({ type: "scatter3d", mode: "markers", x: v.x, y: v.y, z: v.z, name: "model",
        marker: Object.assign({ size: 2, color: paint.vertexcolor || paint.intensity }, paint.vertexcolor ? {} : colour) });
      if (choice.moved) {
        const m = columns(decode(choice.moved, Float32Array));
        out.push({ type: "scatter3d", mode: "markers", x: m.x, y: m.y, z: m.z, name: "moved copy",
          marker: { size: 1.5, color: "#4a78c2", opacity: 0.3 }, hoverinfo: "skip" });
      }
    }
    return out;
  }

  function stats(table, model, choice, picked) {
    table.innerHTML = "";
    const roles = { reported: " (reported)", published: " (published)" };
    const rows = [["group", choice.group + (roles[choice.kind] || " (alternative)")],
      ["chosen", picked === choice ? "yes: Save choices writes it" : "no: " + picked.group + " is chosen"],
      ["why", choice.reason || ""]];
    if (typeof choice.margin === "number") rows.push(["margin", choice.margin.toFixed(2)]);
    if (typeof choice.outside === "number") rows.push(["surface beyond the tolerance", pct(choice.outside)]);
    if (choice.margin === null) rows.push(["margin", "— (the shape's group: no colour decided it)"]);
    if (typeof choice.depth === "number") rows.push(["deepest deviations (99th percentile)", pct(choice.depth) + " of D"]);
    rows.push(["mean deviation of the moved copy", pct(choice.mean, 2) + " of D"]);
    if (choice.colour_mean !== undefined) rows.push(["mean colour deviation of the moved copy", choice.colour_mean.toFixed(1) + " ΔE"]);
    rows.push(["convention", model.convention]);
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
      "<div class='layers'></div><table></table><p class='hint'></p>";
    side.querySelector("h2").textContent = model.name + ": " + model.group + (model.review ? " — review" : "");
    side.querySelector(".id").textContent = model.object_id + " · key " + model.key;
    side.querySelector(".reason").textContent = model.reason;
    const buttons = side.querySelector(".choices");
    const table = side.querySelector("table");
    const hint = side.querySelector(".hint");
    // A flagged model shows its first alternative (what is at stake) while the reported group stays chosen.
    const state = { shown: model.choices[model.review && model.choices.length > 1 ? 1 : 0],
      layer: model.colours && model.convention === "appearance" ? "colour" : "shape" };
    chosen[model.key] = model.choices[0];
    el.setAttribute("data-chosen", model.choices[0].group);
    function show() {
      buttons.querySelectorAll("button.choice").forEach(function (o, k) {
        o.setAttribute("aria-pressed", model.choices[k] === chosen[model.key] ? "true" : "false");
      });
      buttons.querySelectorAll("button.look").forEach(function (o, k) {
        o.setAttribute("aria-current", model.choices[k] === state.shown ? "true" : "false");
      });
      layers.querySelectorAll("button").forEach(function (o) {
        o.setAttribute("aria-pressed", o.getAttribute("data-layer") === state.layer ? "true" : "false");
      });
      el.setAttribute("data-shown", state.shown.group);
      stats(table, model, state.shown, chosen[model.key]);
      hint.textContent = state.layer === "own" ? "The model in its own colours. Blue: the copy moved by the shown group." :
        state.layer === "colour" ? "Colour: how far the colour where the moved copy lands differs from the model's own " +
          "(ΔE) — what the texture tells apart. Blue: the moved copy." :
          "Colour: how far the copy moved by the shown group lands from the surface (% of the diameter) — what " +
          "that group calls details. Blue: the moved copy.";
      return traces(model, state.shown, state.layer);
    }
    model.choices.forEach(function (choice, k) {
      const row = document.createElement("span");
      row.className = "choice-row";
      const b = document.createElement("button");
      b.type = "button";
      b.className = "choice";
      b.textContent = (k < 9 ? (k + 1) + " · " : "") + choice.group + (choice.kind === "published" ? " (published)" :
        choice.kind === "geometry" ? " (shape alone)" : "");
      b.title = "choose " + choice.group + ": what Save choices writes for this model";
      b.setAttribute("data-group", choice.group);
      b.addEventListener("click", function () { decide(model, el, view, state, show, choice); });
      const look = document.createElement("button");
      look.type = "button";
      look.className = "look";
      look.textContent = "show";
      look.title = "show " + choice.group + "'s moved copy and table, without choosing it";
      look.setAttribute("data-group", choice.group);
      look.addEventListener("click", function (e) {
        e.stopPropagation();
        state.shown = choice;
        redraw(view, show());
      });
      row.appendChild(b);
      row.appendChild(look);
      buttons.appendChild(row);
    });
    const layers = side.querySelector(".layers");
    Object.keys(LAYERS).forEach(function (name) {
      if (name !== "shape" && !model.colours) return;
      const b = document.createElement("button");
      b.type = "button";
      b.className = "layer";
      b.textContent = LAYERS[name];
      b.setAttribute("data-layer", name);
      b.addEventListener("click", function () { state.layer = name; redraw(view, show()); });
      layers.appendChild(b);
    });
    el.appendChild(view);
    el.appendChild(side);
    el.addEventListener("click", function () { focus(drawn.indexOf(el), false); });
    return { el: el, view: view, first: show(), pick: function (k) {
      if (k < model.choices.length) decide(model, el, view, state, show, model.choices[k]);
    } };
  }

  const CONFIG = { responsive: true, displaylogo: false };
  /* A new plot, not Plotly.react: react cannot turn a mesh coloured by intensity into one coloured per
     vertex (it draws it black). The layout object, and so the camera, is kept. */
  function redraw(view, traces) { return Plotly.newPlot(view, traces, view.layout, CONFIG); }

  function decide(model, el, view, state, show, choice) {
    state.shown = choice;
    chosen[model.key] = choice;
    decided[model.key] = true;
    el.setAttribute("data-chosen", choice.group);
    el.setAttribute("data-decided", "true");
    redraw(view, show());
    tally();
  }

  function tally() {
    document.getElementById("decided").textContent = Object.keys(decided).length + " decided · " +
      data.models.filter(function (m) { return m.review && !(m.key in decided); }).length + " flagged left";
  }

  const drawn = [];  // the articles, in page order
  const pickers = [];
  let current = 0;
  function focus(k, scroll) {
    if (k < 0 || k >= drawn.length) return;
    drawn.forEach(function (el, j) { el.classList.toggle("current", j === k); });
    current = k;
    if (scroll) drawn[k].scrollIntoView({ block: "start" });
  }
  function step(by) {
    for (let k = current + by; k >= 0 && k < drawn.length; k += by) {
      if (data.models[k].review) { focus(k, true); return; }
    }
  }
  document.addEventListener("keydown", function (e) {
    if (e.ctrlKey || e.metaKey || e.altKey || /^(input|textarea|select)$/i.test(e.target.tagName)) return;
    if (e.key >= "1" && e.key <= "9") { if (pickers[current]) pickers[current](Number(e.key) - 1); }
    else if (e.key === "n") step(1);
    else if (e.key === "p") step(-1);
    else return;
    e.preventDefault();
  });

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
  const plots = data.models.map(function (model, n) {
    const a = article(model, n);
    list.appendChild(a.el);
    drawn.push(a.el);
    pickers.push(a.pick);
    const layout = { margin: { l: 0, r: 0, t: 0, b: 0 }, showlegend: false, paper_bgcolor: "#fff", scene: { aspectmode: "data" } };
    return Plotly.newPlot(a.view, a.first, layout, CONFIG);
  });
  focus(0, false);
  tally();
  Promise.all(plots).then(function () {
    document.body.setAttribute("data-ready", "true");
  }).catch(function (err) {
    document.body.setAttribute("data-ready", "error");
    document.getElementById("counts").textContent = "The page could not be drawn: " + err.message;
  });
})();
