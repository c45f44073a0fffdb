// meshseg viewer: one mesh, one or more segmentations side by side with one (linked) camera.
// The page's data is in <script id="meshseg-meta"> (JSON) and compressed typed arrays that
// window.meshsegInflate (boot.js) returns as ArrayBuffers.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const params = new URLSearchParams(location.search);
// ?unlit: flat colors without lighting, boundary lines or antialiasing (the tests count colors)
const UNLIT = params.has("unlit");
const GRAY = [0.86, 0.86, 0.86];
const UNLABELED = [170 / 255, 170 / 255, 170 / 255];

THREE.ColorManagement.enabled = false; // colors go to the screen as the PNGs' palette gives them

const $ = (id) => document.getElementById(id);
const el = (tag, attrs = {}, text) => {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
};
const pct = (x) => (100 * x).toFixed(1) + "%";

async function typed(spec) {
  const buffer = await window.meshsegInflate(spec.blob);
  const kinds = { float32: Float32Array, uint32: Uint32Array, int32: Int32Array };
  return new kinds[spec.dtype](buffer);
}

function rgb(hex) {
  const n = parseInt(hex.slice(1), 16);
  return [((n >> 16) & 255) / 255, ((n >> 8) & 255) / 255, (n & 255) / 255];
}

// Shared vertices, one color per face: a face's color sits on its last vertex, the
// provoking vertex whose value a `flat` varying takes for the whole triangle. Each face
// is turned (keeping its winding) so that its last vertex is one no other face ends
// with; a face whose three corners are all taken ends with a copy of one. That draws
// about F vertices instead of the 3F of a triangle soup. Normals are flat from the
// shading (flatShading), so they need no vertices of their own either.
// the color (0-1 RGB) of vertex `vertex` in a Uint8 color buffer
function putColor(data, vertex, c) {
  data[3 * vertex] = Math.round(c[0] * 255);
  data[3 * vertex + 1] = Math.round(c[1] * 255);
  data[3 * vertex + 2] = Math.round(c[2] * 255);
}

function flatDrawing(positions, index) {
  const F = index.length / 3;
  const V = positions.length / 3;
  const drawn = new Uint32Array(F * 3);
  const copies = [];
  const taken = new Uint8Array(V);
  for (let f = 0; f < F; f++) {
    const a = index[3 * f], b = index[3 * f + 1], c = index[3 * f + 2];
    let tri;
    if (!taken[c]) tri = [a, b, c];
    else if (!taken[a]) tri = [b, c, a];
    else if (!taken[b]) tri = [c, a, b];
    else tri = [a, b, V + copies.push(c) - 1];
    if (tri[2] < V) taken[tri[2]] = 1;
    drawn.set(tri, 3 * f);
  }
  const total = V + copies.length;
  const xyz = new Float32Array(total * 3);
  xyz.set(positions);
  copies.forEach((v, i) => xyz.set(positions.subarray(3 * v, 3 * v + 3), 3 * (V + i)));
  const lastOf = new Uint32Array(F); // the vertex that carries face f's color
  const faceOf = new Int32Array(total).fill(-1); // and back
  for (let f = 0; f < F; f++) {
    lastOf[f] = drawn[3 * f + 2];
    faceOf[lastOf[f]] = f;
  }
  return { xyz, drawn, lastOf, faceOf, total };
}

export async function start() {
  const meta = JSON.parse($("meshseg-meta").textContent);
  const positions = await typed(meta.positions);
  const index = await typed(meta.index);
  const F = index.length / 3;
  const labellings = [];
  for (const item of meta.labellings) {
    const colors = {};
    for (const [id, hex] of Object.entries(item.colors)) colors[id] = rgb(hex);
    const segments = {};
    for (const s of item.segments) segments[s.id] = s;
    labellings.push({
      ...item,
      labels: await typed(item.labels),
      boundary: await typed(item.boundary),
      colorOf: (label) => colors[label] || UNLABELED,
      segmentOf: segments,
    });
  }

  // the run's merge tree (meta.parts): the parts slider cuts it at any count, into one more
  // labelling whose labels, boundaries and segment table are recomputed in place (setCut)
  let parts = null;
  if (meta.parts) {
    const palette = {};
    for (const [id, hex] of Object.entries(meta.parts.colors)) palette[id] = rgb(hex);
    parts = {
      ...meta.parts,
      pieces: await typed(meta.parts.pieces),
      edges: await typed(meta.parts.boundary),
      sides: await typed(meta.parts.sides),
      labelling: labellings.length,
    };
    labellings.push({
      name: "the merge tree's cut",
      k: 0,
      labels: new Int32Array(F),
      boundary: new Uint32Array(0),
      segments: [],
      segmentOf: {},
      colorOf: (label) => palette[label] || UNLABELED,
    });
  }

  const { xyz, drawn, lastOf, faceOf, total } = flatDrawing(positions, index);
  // a lighter copy drawn while the view turns (meta.turning), its faces mapped to drawn ones
  let light = null;
  if (meta.turning) {
    const lp = await typed(meta.turning.positions);
    const li = await typed(meta.turning.index);
    light = { ...flatDrawing(lp, li), source: await typed(meta.turning.source), F: li.length / 3 };
  }
  const position = new THREE.BufferAttribute(xyz, 3);
  const corners = new THREE.BufferAttribute(positions, 3);
  for (const chunk of ["color_pars_vertex", "color_pars_fragment"])
    THREE.ShaderChunk[chunk] = THREE.ShaderChunk[chunk].replaceAll("varying vec", "flat varying vec");

  const renderer = new THREE.WebGLRenderer({ antialias: !UNLIT, preserveDrawingBuffer: true });
  renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
  renderer.setPixelRatio(UNLIT ? 1 : Math.min(window.devicePixelRatio || 1, 2));
  renderer.setClearColor(0xffffff, 1);
  renderer.setScissorTest(true);
  const box = $("canvas-box");
  box.appendChild(renderer.domElement);

  const base = new THREE.BufferGeometry();
  base.setAttribute("position", corners);
  base.computeBoundingBox();
  base.computeBoundingSphere();
  const center = base.boundingBox.getCenter(new THREE.Vector3());
  const radius = base.boundingSphere.radius || 1;
  const camera = new THREE.PerspectiveCamera(30, 1, radius / 100, radius * 100);
  const headlight = new THREE.DirectionalLight(0xffffff, 0.72 * Math.PI);
  headlight.position.set(-0.25, 0.35, 1.0);
  camera.add(headlight);

  function surface() {
    return UNLIT
      ? new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide })
      : new THREE.MeshLambertMaterial({
          vertexColors: true,
          flatShading: true,
          side: THREE.DoubleSide,
          polygonOffset: true,
          polygonOffsetFactor: 1,
          polygonOffsetUnits: 1,
        });
  }
  const panes = meta.panes.map((spec) => {
    const scene = new THREE.Scene();
    scene.add(new THREE.AmbientLight(0xffffff, 0.28 * Math.PI));
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", position);
    geometry.setIndex(new THREE.BufferAttribute(drawn, 1));
    const colors = new THREE.BufferAttribute(new Uint8Array(total * 3), 3, true);
    geometry.setAttribute("color", colors);
    const material = surface();
    const mesh = new THREE.Mesh(geometry, material);
    const wire = new THREE.Mesh(
      geometry,
      new THREE.MeshBasicMaterial({ color: 0x000000, wireframe: true, transparent: true, opacity: 0.18 })
    );
    wire.visible = false;
    const lineGeometry = new THREE.BufferGeometry();
    lineGeometry.setAttribute("position", corners);
    const lines = new THREE.LineSegments(lineGeometry, new THREE.LineBasicMaterial({ color: 0x1a1a1a }));
    lines.visible = !UNLIT;
    scene.add(mesh, wire, lines);
    let lighter = null;
    if (light) {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(light.xyz, 3));
      g.setIndex(new THREE.BufferAttribute(light.drawn, 1));
      const c = new THREE.BufferAttribute(new Uint8Array(light.total * 3), 3, true);
      g.setAttribute("color", c);
      lighter = { geometry: g, colors: c, mesh: new THREE.Mesh(g, material) };
      lighter.mesh.visible = false;
      scene.add(lighter.mesh);
    }
    return { spec, scene, geometry, colors, mesh, wire, lines, lighter, labelling: spec.labelling };
  });

  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.copy(center);
  controls.addEventListener("change", () => requestRender());

  // cut: the parts of the merge tree's cut shown (null: a labelling of the run, or a level)
  const state = { isolated: null, selected: null, highlight: null, level: null, turning: false, cut: null };
  // while the view turns, the lighter copy (if any) stands in for the drawn mesh
  function setTurning(on) {
    if (!light || state.turning === on) return;
    state.turning = on;
    for (const p of panes) {
      p.mesh.visible = !on;
      p.lighter.mesh.visible = on;
      p.lines.visible = !on && !UNLIT && $("opt-lines").checked;
      p.wire.visible = !on && $("opt-wire").checked;
    }
    requestRender();
  }
  controls.addEventListener("start", () => setTurning(true));
  controls.addEventListener("end", () => setTurning(false));

  // ---------------------------------------------------------------- colors and labels
  function paint(pane) {
    const L = labellings[pane.labelling];
    const data = pane.colors.array;
    const keep = state.highlight;
    for (let f = 0; f < F; f++) {
      const label = L.labels[f];
      putColor(data, lastOf[f], keep && !keep[f] ? GRAY : L.colorOf(label));
    }
    pane.colors.needsUpdate = true;
    pane.lines.geometry.setIndex(new THREE.BufferAttribute(L.boundary, 1));
    let faces = drawn;
    if (state.isolated !== null) {
      const picked = [];
      for (let f = 0; f < F; f++)
        if (L.labels[f] === state.isolated) picked.push(drawn[3 * f], drawn[3 * f + 1], drawn[3 * f + 2]);
      faces = new Uint32Array(picked);
    }
    pane.geometry.setIndex(new THREE.BufferAttribute(faces, 1));
    if (pane.lighter) paintLighter(pane, L, keep);
  }
  function paintLighter(pane, L, keep) {
    const data = pane.lighter.colors.array;
    const picked = [];
    for (let g = 0; g < light.F; g++) {
      const f = light.source[g]; // the drawn face this one stands for
      putColor(data, light.lastOf[g], keep && !keep[f] ? GRAY : L.colorOf(L.labels[f]));
      if (state.isolated !== null && L.labels[f] === state.isolated)
        picked.push(light.drawn[3 * g], light.drawn[3 * g + 1], light.drawn[3 * g + 2]);
    }
    pane.lighter.colors.needsUpdate = true;
    const faces = state.isolated === null ? light.drawn : new Uint32Array(picked);
    pane.lighter.geometry.setIndex(new THREE.BufferAttribute(faces, 1));
  }
  function paintAll() {
    panes.forEach(paint);
    buildLegend();
    requestRender();
  }

  // ---------------------------------------------------------------- rendering
  let pending = false;
  function requestRender() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(render);
  }
  function size() {
    const w = box.clientWidth, h = box.clientHeight;
    renderer.setSize(w, h, false);
    camera.aspect = w / panes.length / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
  function render() {
    pending = false;
    const w = box.clientWidth, h = box.clientHeight;
    const pw = w / panes.length;
    panes.forEach((pane, i) => {
      renderer.setViewport(i * pw, 0, pw, h);
      renderer.setScissor(i * pw, 0, pw, h);
      pane.scene.add(camera); // the camera carries the headlight: one parent at a time
      renderer.render(pane.scene, camera);
    });
  }
  new ResizeObserver(() => {
    size();
    requestRender();
  }).observe(box);

  const VIEWS = { front: [0, 0, 1], back: [0, 0, -1], side: [1, 0, 0], top: [0, 1, 0.0001], iso: [0.7, 0.45, 0.8] };
  function setView(name) {
    const dir = new THREE.Vector3(...VIEWS[name]).normalize();
    const fit = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2)) * (camera.aspect < 1 ? 1 / camera.aspect : 1);
    camera.position.copy(center).addScaledVector(dir, fit * 1.02);
    camera.up.set(0, name === "top" ? 0 : 1, name === "top" ? -1 : 0);
    controls.target.copy(center);
    camera.lookAt(center);
    controls.update();
    requestRender();
  }

  // ---------------------------------------------------------------- picking
  const raycaster = new THREE.Raycaster();
  function pick(clientX, clientY) {
    const rect = renderer.domElement.getBoundingClientRect();
    const pw = rect.width / panes.length;
    const i = Math.floor((clientX - rect.left) / pw);
    if (i < 0 || i >= panes.length || clientY < rect.top || clientY > rect.bottom) return null;
    const ndc = new THREE.Vector2(((clientX - rect.left - i * pw) / pw) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
    raycaster.setFromCamera(ndc, camera);
    const hit = raycaster.intersectObject(panes[i].mesh, false)[0];
    if (!hit) return { pane: i, face: -1, label: null };
    const face = faceOf[hit.face.c];
    return { pane: i, face, label: labellings[panes[i].labelling].labels[face] };
  }
  function project(paneIndex, face) {
    const rect = renderer.domElement.getBoundingClientRect();
    const pw = rect.width / panes.length;
    const p = new THREE.Vector3();
    for (let c = 0; c < 3; c++) p.add(new THREE.Vector3().fromArray(positions, 3 * index[3 * face + c]));
    p.multiplyScalar(1 / 3).project(camera);
    return { x: rect.left + paneIndex * pw + ((p.x + 1) / 2) * pw, y: rect.top + ((1 - p.y) / 2) * rect.height };
  }

  function describe(paneIndex, label) {
    const L = labellings[panes[paneIndex].labelling];
    const s = L.segmentOf[label];
    const body = $("info-body");
    body.textContent = "";
    if (!s) {
      body.textContent = "No segment here.";
      return;
    }
    const head = el("div");
    const sw = el("span", { class: "swatch" });
    sw.style.background = "rgb(" + L.colorOf(label).map((x) => Math.round(255 * x)).join(",") + ")";
    head.append(sw, el("b", { id: "info-segment" }, "segment " + label), " of " + L.name);
    const facts = el("div", {}, s.faces.toLocaleString() + " faces, " + pct(s.area) + " of the area");
    const table = el("table");
    const header = el("tr");
    header.append(el("th", {}, "neighbour"), el("th", {}, "boundary length"));
    table.append(header);
    for (const [j, length] of s.neighbours) {
      const tr = el("tr");
      const cell = el("td");
      const sj = el("span", { class: "swatch" });
      sj.style.background = "rgb(" + L.colorOf(j).map((x) => Math.round(255 * x)).join(",") + ")";
      cell.append(sj, "segment " + j);
      tr.append(cell, el("td", { class: "num" }, length.toPrecision(4)));
      table.append(tr);
    }
    body.append(head, facts, s.neighbours.length ? table : el("div", {}, "no neighbours"));
  }

  let hoverQueued = null;
  renderer.domElement.addEventListener("pointermove", (event) => {
    if (state.selected || event.buttons) return;
    const queued = hoverQueued === null;
    hoverQueued = [event.clientX, event.clientY];
    if (queued)
      setTimeout(() => {
        const [x, y] = hoverQueued;
        hoverQueued = null;
        const hit = pick(x, y);
        if (hit && hit.label !== null && !state.selected) describe(hit.pane, hit.label);
      }, 60);
  });
  let down = null;
  renderer.domElement.addEventListener("pointerdown", (e) => (down = [e.clientX, e.clientY]));
  renderer.domElement.addEventListener("pointerup", (event) => {
    if (!down || Math.hypot(event.clientX - down[0], event.clientY - down[1]) > 4) return;
    const hit = pick(event.clientX, event.clientY);
    if (hit && hit.label !== null) {
      state.selected = { pane: hit.pane, label: hit.label, face: hit.face };
      describe(hit.pane, hit.label);
    } else {
      state.selected = null;
      $("info-body").textContent = "Hover or click a segment.";
    }
  });

  // ---------------------------------------------------------------- legend
  function buildLegend() {
    const legend = $("legend");
    legend.textContent = "";
    const shown = [...new Set(panes.map((p) => p.labelling))];
    for (const li of shown) {
      const L = labellings[li];
      if (shown.length > 1) legend.append(el("div", { class: "pane-name" }, L.name));
      for (const s of L.segments) {
        const row = el("div", { "data-label": s.id, class: state.isolated === s.id ? "on" : "" });
        const sw = el("span", { class: "swatch" });
        sw.style.background = "rgb(" + L.colorOf(s.id).map((x) => Math.round(255 * x)).join(",") + ")";
        row.append(sw, "segment " + s.id + " · " + s.faces.toLocaleString() + " faces · " + pct(s.area));
        row.addEventListener("click", () => isolate(state.isolated === s.id ? null : s.id));
        legend.append(row);
      }
    }
  }
  function isolate(label) {
    state.isolated = label;
    paintAll();
  }
  $("show-all").addEventListener("click", () => {
    state.isolated = null;
    state.highlight = null;
    state.node = null;
    document.querySelectorAll("#tree .node.on").forEach((n) => n.classList.remove("on"));
    paintAll();
  });

  const titles = $("pane-titles");
  if (UNLIT) titles.style.display = "none"; // nothing but the mesh colors on the canvas
  for (const pane of panes) titles.append(el("div", {}, pane.spec.title));

  // ---------------------------------------------------------------- tree
  const tree = meta.tree;
  function setLevel(d) {
    state.level = d;
    if (parts) leaveCut();
    $("level").value = String(d);
    for (const pane of panes) pane.labelling = tree.levels[d - 1];
    panes.forEach((pane, i) => (titles.children[i].textContent = "level " + d));
  }
  function highlightNode(node) {
    // the node's faces, colored by the level shown (its descendants there) or its own level,
    // or by the merge tree's cut when the parts slider shows one
    const depth = Math.max(node.depth, 1);
    if (state.cut === null) setLevel(Math.max(depth, state.level || 1));
    const L = labellings[tree.levels[depth - 1]];
    const keep = new Uint8Array(F); // 1: a face of the node
    if (node.depth === 0) keep.fill(1);
    else {
      const label = node.labels[String(depth)];
      for (let f = 0; f < F; f++) keep[f] = L.labels[f] === label ? 1 : 0;
    }
    state.highlight = keep;
    state.isolated = null;
    state.node = node.id;
    document.querySelectorAll("#tree .node").forEach((n) => n.classList.toggle("on", n.dataset.node === String(node.id)));
    paintAll();
  }
  if (tree) {
    $("tree-box").hidden = false;
    $("level-box").hidden = false;
    tree.levels.forEach((_, i) => $("level").append(el("option", { value: String(i + 1) }, String(i + 1))));
    if (meta.parts) $("level").append(el("option", { value: "", disabled: "", hidden: "" }, "–")); // a cut shown
    $("level").addEventListener("change", (e) => {
      state.isolated = null; // a highlighted node stays: its faces are the same at every level
      setLevel(Number(e.target.value));
      paintAll();
    });
    const byId = {};
    for (const n of tree.nodes) byId[n.id] = n;
    const rootArea = byId[0].area || 1;
    function item(n) {
      const li = el("li");
      const label = el("span", { class: "node", "data-node": String(n.id) }, n.parent === null ? "mesh" : "segment " + n.id);
      const bits = [n.faces.toLocaleString() + " faces", pct(n.area / rootArea)];
      if (n.children.length) bits.push("k=" + n.k);
      if (n.contrast !== null && n.contrast !== undefined) bits.push("contrast " + Number(n.contrast).toFixed(2));
      if (n.stop) bits.push("stop: " + n.stop);
      const info = el("span", { class: "meta" }, " " + bits.join(", "));
      label.addEventListener("click", (e) => {
        e.preventDefault();
        highlightNode(n);
      });
      if (n.children.length) {
        const details = el("details", { open: "" });
        const summary = el("summary");
        summary.append(label, info);
        const ul = el("ul");
        n.children.forEach((c) => ul.append(item(byId[c])));
        details.append(summary, ul);
        li.append(details);
      } else {
        li.append(el("span", { class: "leaf" }), label, info);
      }
      return li;
    }
    const ul = el("ul");
    ul.append(item(byId[0]));
    $("tree").append(ul);
    setLevel(1);
  }

  // ---------------------------------------------------------------- parts slider
  // The cut with n parts: the first n_pieces - n merges applied (absorbed joins kept), the
  // parts numbered in the order of their first face, as Result.at(n) numbers them. The
  // pieces come numbered by their first face on the full mesh (those with no face left
  // last), so walking the pieces in order numbers the parts, on a display copy too.
  function cutParts(n) {
    const N = parts.n_pieces;
    const parent = new Int32Array(N);
    for (let p = 0; p < N; p++) parent[p] = p;
    for (let s = 0; s < N - n; s++) parent[parts.merges[s][1]] = parts.merges[s][0];
    const part = new Int32Array(N).fill(-1); // the part of every piece
    const ofRoot = new Int32Array(N).fill(-1);
    let count = 0;
    for (let p = 0; p < parts.present; p++) {
      let r = p;
      while (parent[r] !== r) r = parent[r];
      if (ofRoot[r] < 0) ofRoot[r] = count++;
      part[p] = ofRoot[r];
    }
    return { part, count };
  }
  // recompute the cut's labelling: labels, boundary lines, and the segment table from the
  // pieces' (full-mesh faces, area shares and boundary lengths, summed over each part)
  function setCut(n) {
    n = Math.min(Math.max(Math.round(n), parts.min_count), parts.n_pieces);
    const { part, count } = cutParts(n);
    const L = labellings[parts.labelling];
    for (let f = 0; f < F; f++) L.labels[f] = part[parts.pieces[f]];
    const lines = [];
    for (let e = 0; e < parts.sides.length / 2; e++)
      if (part[parts.sides[2 * e]] !== part[parts.sides[2 * e + 1]]) lines.push(parts.edges[2 * e], parts.edges[2 * e + 1]);
    L.boundary = new Uint32Array(lines);
    const rows = [];
    for (let i = 0; i < count; i++) rows.push({ id: i, faces: 0, area: 0, near: new Map() });
    for (const s of parts.segments) {
      const row = rows[part[s.id]];
      row.faces += s.faces;
      row.area += s.area;
      for (const [q, length] of s.neighbours)
        if (part[q] !== row.id) row.near.set(part[q], (row.near.get(part[q]) || 0) + length);
    }
    L.segments = rows.map((r) => ({ id: r.id, faces: r.faces, area: r.area, neighbours: [...r.near].sort((a, b) => b[1] - a[1]) }));
    L.segmentOf = {};
    for (const s of L.segments) L.segmentOf[s.id] = s;
    L.k = count;
    L.name = "the cut at " + n + " parts";
    state.cut = n;
    state.level = null;
    if (tree) $("level").value = ""; // no level is shown
    for (const pane of panes) pane.labelling = parts.labelling;
    panes.forEach((pane, i) => (titles.children[i].textContent = n + " parts (merge tree)"));
    state.isolated = null; // the cut's parts are numbered anew
    $("parts-box").classList.remove("idle");
    showCount(n);
    paintAll();
    if (state.selected) {
      // the clicked face's part in the new cut
      state.selected.label = L.labels[state.selected.face];
      describe(state.selected.pane, state.selected.label);
    }
  }
  // the count, and the salience of the boundary the next merge (one part fewer) removes
  function showCount(n) {
    $("parts-count").textContent = n + (n === 1 ? " part" : " parts");
    const next = parts.n_pieces - n; // the merge that takes n parts to n - 1
    let text = "no merge left";
    if (next < parts.merges.length) {
      const salience = parts.salience[next];
      text = salience === null ? "next merge: forced (a piece under the area floor)" : "next merge removes a boundary of salience " + salience.toFixed(3);
    }
    $("parts-next").textContent = text;
  }
  // a level shown: the slider keeps its place, dimmed unless the level is its cut
  function leaveCut() {
    const same = state.level === 1 && Number($("parts").value) === parts.start;
    state.cut = null;
    $("parts-box").classList.toggle("idle", !same);
  }
  if (parts) {
    const slider = $("parts");
    slider.min = String(parts.min_count);
    slider.max = String(parts.n_pieces);
    slider.value = String(parts.start);
    $("parts-box").hidden = false;
    $("parts-box").classList.remove("idle"); // the page starts at the slider's cut
    showCount(parts.start);
    slider.addEventListener("input", () => setCut(Number(slider.value)));
  }

  // ---------------------------------------------------------------- toolbar
  document.querySelectorAll("#toolbar [data-view]").forEach((b) => b.addEventListener("click", () => setView(b.dataset.view)));
  $("opt-wire").addEventListener("change", (e) => {
    panes.forEach((p) => (p.wire.visible = e.target.checked));
    requestRender();
  });
  $("opt-lines").addEventListener("change", (e) => {
    panes.forEach((p) => (p.lines.visible = e.target.checked));
    requestRender();
  });

  size();
  paintAll();
  setView("front");
  render();
  const m = meta.mesh;
  const loadSeconds = performance.now() / 1000;
  $("status").textContent =
    (m.decimated ? "showing " + m.shown_faces.toLocaleString() + " faces · " : "") +
    (light ? light.F.toLocaleString() + " while turning · " : "") +
    "three.js " + meta.three + " · ready in " + loadSeconds.toFixed(2) + " s";

  // ---------------------------------------------------------------- test API
  window.meshsegViewer = {
    meta,
    faces: F,
    loadSeconds,
    panes: panes.length,
    pick,
    project,
    render,
    setView,
    isolate,
    setTurning,
    controls,
    // faces pane 0 draws now: the lighter copy's while the view turns
    drawnFaces() {
      const p = panes[0];
      const m = state.turning ? p.lighter.mesh : p.mesh;
      return m.geometry.index.count / 3;
    },
    // a pixel of pane `paneIndex` where a click lands on segment `label`, or null
    findPixel(paneIndex, label) {
      render();
      const L = labellings[panes[paneIndex].labelling];
      const faces = [];
      for (let f = 0; f < F; f++) if (L.labels[f] === label) faces.push(f);
      const step = Math.max(1, Math.floor(faces.length / 400));
      // a whole pixel whose neighbourhood (3 px each way) is all this segment
      const inside = (x, y) => {
        for (const [dx, dy] of [[0, 0], [3, 0], [-3, 0], [0, 3], [0, -3]]) {
          const hit = pick(x + dx, y + dy);
          if (!hit || hit.label !== label) return false;
        }
        return true;
      };
      for (let i = 0; i < faces.length; i += step) {
        const p = project(paneIndex, faces[i]);
        const x = Math.round(p.x), y = Math.round(p.y);
        if (inside(x, y)) return { x, y, face: faces[i] };
      }
      return null;
    },
    highlighted() {
      if (!state.highlight) return null;
      const faces = [];
      state.highlight.forEach((on, f) => on && faces.push(f));
      return faces;
    },
    colorsOf(paneIndex) {
      const data = panes[paneIndex].colors.array;
      const seen = new Set();
      for (let f = 0; f < F; f++) {
        const v = 3 * lastOf[f];
        seen.add(data[v] + "," + data[v + 1] + "," + data[v + 2]);
      }
      return [...seen];
    },
    state() {
      return { level: state.level, isolated: state.isolated, selected: state.selected, node: state.node ?? null, cut: state.cut };
    },
    // the label of every drawn face in pane `paneIndex`
    labels(paneIndex) {
      return Array.from(labellings[panes[paneIndex].labelling].labels);
    },
    // move the parts slider to n as a user would (an input event)
    setParts(n) {
      const slider = $("parts");
      slider.value = String(n);
      slider.dispatchEvent(new Event("input"));
      render();
    },
  };
  document.body.dataset.ready = "1";
  window.dispatchEvent(new Event("meshseg-ready"));
}
