/* The pimech report page: draws the data that pimech.view embeds in the page. */
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("pimech-data").textContent);
  const D = data.report.diameter;

  function num(x, digits) {
    return Number(x).toPrecision(digits || 5).replace(/\.?0+(e|$)/, "$1");
  }

  function vec(v, digits) {
    const scale = Math.max.apply(null, v.map(Math.abs)) || 1;
    return "[" + v.map(function (x) { return num(Math.abs(x) < 1e-7 * scale ? 0 : x, digits || 4); }).join(", ") + "]";
  }

  // Binary little-endian PLY as pimech.view.ply_bytes writes it.
  function parsePly(buffer) {
    const bytes = new Uint8Array(buffer);
    const marker = "end_header\n";
    let text = "";
    let end = -1;
    for (let i = 0; i < Math.min(bytes.length, 1024); i++) {
      text += String.fromCharCode(bytes[i]);
      if (text.endsWith(marker)) { end = i + 1; break; }
    }
    if (end < 0) throw new Error("the preview is not a PLY file");
    const nv = Number(/element vertex (\d+)/.exec(text)[1]);
    const faceMatch = /element face (\d+)/.exec(text);
    const view = new DataView(buffer, end);
    const x = new Array(nv), y = new Array(nv), z = new Array(nv);
    for (let i = 0; i < nv; i++) {
      x[i] = view.getFloat32(12 * i, true);
      y[i] = view.getFloat32(12 * i + 4, true);
      z[i] = view.getFloat32(12 * i + 8, true);
    }
    const out = { x: x, y: y, z: z, faces: null };
    if (faceMatch) {
      const nf = Number(faceMatch[1]);
      const i = new Array(nf), j = new Array(nf), k = new Array(nf);
      let offset = 12 * nv;
      for (let f = 0; f < nf; f++) {
        i[f] = view.getInt32(offset + 1, true);
        j[f] = view.getInt32(offset + 5, true);
        k[f] = view.getInt32(offset + 9, true);
        offset += 13;
      }
      out.faces = { i: i, j: j, k: k };
    }
    return out;
  }

  function loadPreview() {
    if (data.preview_base64) {
      const raw = atob(data.preview_base64);
      const bytes = new Uint8Array(raw.length);
      for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
      return Promise.resolve(parsePly(bytes.buffer));
    }
    return fetch(data.preview_src).then(function (r) {
      if (!r.ok) throw new Error("the preview answered " + r.status);
      return r.arrayBuffer();
    }).then(parsePly);
  }

  function summary() {
    const r = data.report;
    const rows = [
      ["group", data.group ? data.group + (data.order === null ? " (infinite)" : " (order " + data.order + ")") : "not analysed"],
      ["source of the group", data.source || "—"],
      ["review", data.review ? "flagged — a close call: " + data.reason : (data.reason || "—")],
      ["alternatives", data.alternatives.length ? data.alternatives.map(function (a) {
        return a.group + " (" + a.reason + ")";
      }).join("; ") : "—"],
      ["kind", r.kind + " (" + r.n_vertices + " vertices, " + r.n_faces + " faces)"],
      ["mass model", r.inertia],
      ["diameter", num(D)],
      ["centroid", vec(r.centroid)],
      ["PA origin", vec(r.origin)],
      ["principal moments", vec(r.principal_moments)],
      ["model", r.source],
    ];
    const table = document.getElementById("summary");
    pimechView.fillTable(table, rows);
    if (data.rule) {
      const rule = data.rule;
      document.getElementById("rule").textContent =
        "Tolerance " + num(100 * rule.tolerance, 3) + " % of the diameter (" + num(rule.distance, 4) +
        "): a rotation is a symmetry when the rotated surface comes back within that distance on at least " +
        num(100 - 100 * rule.detail_area, 3) + " % of its area and within " + num(rule.mean_limit, 4) +
        " on average — details on up to " + num(100 * rule.detail_area, 3) + " % of the surface are ignored.";
    }
  }

  function scene(mesh) {
    const L = 0.6 * D;
    const traces = [];
    if (mesh.faces) {
      traces.push({ type: "mesh3d", x: mesh.x, y: mesh.y, z: mesh.z, i: mesh.faces.i, j: mesh.faces.j, k: mesh.faces.k,
        color: "#b8c2cc", opacity: 0.55, flatshading: true, hoverinfo: "skip",
        lighting: { ambient: 0.55, diffuse: 0.7, specular: 0.1 } });
    } else {
      traces.push({ type: "scatter3d", mode: "markers", x: mesh.x, y: mesh.y, z: mesh.z, hoverinfo: "skip",
        marker: { size: 1.6, color: "#8a96a3" } });
    }
    ["x", "y", "z"].forEach(function (name, c) {
      const end = [0, 0, 0];
      end[c] = L;
      traces.push({ type: "scatter3d", mode: "lines+text", x: [0, end[0]], y: [0, end[1]], z: [0, end[2]],
        line: { color: data.axes_colours[c], width: 9 }, text: ["", name + "  λ" + (c + 1) + " = " + num(data.report.principal_moments[c], 4)],
        textfont: { color: data.axes_colours[c], size: 13 }, hoverinfo: "text", name: "PA " + name });
    });
    data.symmetry_axes.forEach(function (s) {
      // Through the origin, past the model; the order is written at the negative end,
      // clear of the PA axes' labels.
      const a = s.axis, k = 0.9 * L;
      traces.push({ type: "scatter3d", mode: "lines+text", x: [-k * a[0], k * a[0]], y: [-k * a[1], k * a[1]],
        z: [-k * a[2], k * a[2]], line: { color: data.symmetry_colours[s.kind], width: 5, dash: "dash" },
        text: [s.order, ""], textfont: { color: data.symmetry_colours[s.kind], size: 17 }, hoverinfo: "text",
        textposition: "bottom center", name: s.order + "-fold axis" });
    });
    const layout = { margin: { l: 0, r: 0, t: 0, b: 0 }, showlegend: false, paper_bgcolor: "#fff",
      scene: { aspectmode: "data", xaxis: { title: { text: "x" } }, yaxis: { title: { text: "y" } }, zaxis: { title: { text: "z" } } } };
    return Plotly.newPlot("model-view", traces, layout, { responsive: true, displaylogo: false });
  }

  function charts() {
    const list = document.getElementById("chart-list");
    if (!data.tested.length) {
      list.textContent = "No symmetry was tested (analysed without symmetry detection).";
      return;
    }
    const rule = data.rule;
    data.tested.forEach(function (t, n) {
      const div = document.createElement("div");
      div.className = "chart";
      div.id = "chart-" + n;
      list.appendChild(div);
      const p = t.profile;
      const outside = p.outside.map(function (v) { return 100 * v; });
      const mean = p.mean.map(function (v) { return 100 * v / D; });
      const accepted = p.angles_deg.map(function (a) {
        if (t.type === "continuous") return true;
        if (t.type !== "discrete") return false;
        const step = 360 / t.fold;
        return Math.abs(a / step - Math.round(a / step)) < 1e-6;
      });
      const found = t.type === "continuous" ? "continuous (∞)" : t.type === "discrete" ? t.fold + "-fold" : "no symmetry";
      const margin = t.margin === null || t.margin === undefined ? "" : ", margin " + num(t.margin, 2);
      const traces = [
        { x: p.angles_deg, y: outside, mode: "lines", name: "surface outside the tolerance (%)", line: { color: "#1f77b4" } },
        { x: p.angles_deg, y: mean, mode: "lines", name: "mean deviation (% of the diameter)", yaxis: "y2", line: { color: "#ff7f0e" } },
        { x: p.angles_deg.filter(function (_, i) { return accepted[i]; }), y: outside.filter(function (_, i) { return accepted[i]; }),
          mode: "markers", name: "accepted angles", marker: { color: "#1a7f37", size: 8 } },
      ];
      const layout = {
        title: { text: "axis " + vec(t.axis, 3) + ": " + found + margin, font: { size: 13 } },
        margin: { l: 48, r: 52, t: 36, b: 70 }, legend: { orientation: "h", y: -0.42, font: { size: 10 } },
        xaxis: { title: { text: "angle (°)", standoff: 4 }, range: [0, 360], dtick: 45 },
        yaxis: { title: { text: "outside (%)" }, rangemode: "tozero" },
        yaxis2: { title: { text: "mean (% D)" }, overlaying: "y", side: "right", rangemode: "tozero", showgrid: false },
        shapes: rule ? [
          { type: "line", xref: "paper", x0: 0, x1: 1, y0: 100 * rule.detail_area, y1: 100 * rule.detail_area, line: { color: "#1f77b4", dash: "dash", width: 1 } },
          { type: "line", xref: "paper", yref: "y2", x0: 0, x1: 1, y0: 100 * rule.mean_limit / D, y1: 100 * rule.mean_limit / D, line: { color: "#ff7f0e", dash: "dash", width: 1 } },
        ] : [],
      };
      Plotly.newPlot(div, traces, layout, { responsive: true, displaylogo: false });
    });
  }

  function decide() {
    // A person's choice among the reported group and its alternatives, posted with the model file.
    if (!data.choices.length || !data.upload_href) return;
    const box = document.getElementById("decide");
    box.hidden = false;
    let picked = null;
    const apply = document.getElementById("apply-choice");
    const file = document.getElementById("model-file");
    const status = document.getElementById("decide-status");
    function ready() { apply.disabled = !(picked && file.files.length); }
    data.choices.forEach(function (choice, n) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = choice.group + (n === 0 ? " (reported)" : "");
      b.setAttribute("data-group", choice.group);
      b.setAttribute("aria-pressed", "false");
      b.addEventListener("click", function () {
        document.querySelectorAll("#choices button").forEach(function (o) { o.setAttribute("aria-pressed", "false"); });
        b.setAttribute("aria-pressed", "true");
        picked = choice;
        ready();
      });
      document.getElementById("choices").appendChild(b);
    });
    file.addEventListener("change", ready);
    apply.addEventListener("click", function () {
      const form = new FormData();
      form.append("file", file.files[0], file.files[0].name);
      form.append("symmetries", new Blob([JSON.stringify(picked.symmetries)], { type: "application/json" }));
      status.textContent = "analysing…";
      fetch(data.upload_href, { method: "POST", body: form }).then(function (r) {
        return r.json().then(function (body) {
          if (!r.ok) throw new Error(body.detail || body.title || String(r.status));
          return body;
        });
      }).then(function (report) {
        status.textContent = report.symmetry.group + " (" + report.symmetry.source + ")";
        document.body.setAttribute("data-applied", report.object_id);
        window.location.href = data.upload_href + "/" + report.object_id + "/view";
      }).catch(function (err) { status.textContent = "not applied: " + err.message; });
    });
  }

  document.getElementById("group").textContent = data.group || "no symmetry analysis";
  decide();
  document.getElementById("review-flag").hidden = !data.review;
  document.getElementById("object-id").textContent = data.object_id;
  document.getElementById("report-link").href = data.report_href;
  document.getElementById("bop-link").href = data.bop_href;
  summary();
  charts();
  loadPreview().then(scene).then(function () {
    document.body.setAttribute("data-ready", "true");
  }).catch(function (err) {
    document.getElementById("status").textContent = "The preview could not be drawn: " + err.message;
    document.body.setAttribute("data-ready", "error");
  });
})();
