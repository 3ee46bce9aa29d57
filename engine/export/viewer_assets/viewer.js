// modsynth design viewer: a classic script (no modules), so that viewer.html also draws
// when opened from file://.  It needs window.MS3 = {THREE, OrbitControls, URDFLoader}
// (vendor.js) and the design's data in <script type="application/json" id="modsynth-data">
// (written by engine/export/viewer.py).  World frame: z up, metres, as in the task spec.
// window.modsynthViewer exposes the state for tests: ready, play(), pause(), setTime(t),
// showTsl(k), showRow(r), showDesign(index or "reported"), state(), armPixelFraction(), pathObjects.
(function () {
  "use strict";
  const { THREE, OrbitControls, URDFLoader } = window.MS3;
  const data = JSON.parse(document.getElementById("modsynth-data").textContent);
  const $ = (id) => document.getElementById(id);

  const canvas = $("view");
  // software WebGL (SwiftShader, llvmpipe) is fill-rate bound: no MSAA there
  const software = (() => {
    const gl = document.createElement("canvas").getContext("webgl2");
    const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
    const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : "";
    return /swiftshader|llvmpipe|software/i.test(name);
  })();
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: !software, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xeef1f5);
  const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
  camera.up.set(0, 0, 1);
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;

  scene.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 2.2);
  sun.position.set(2, -3, 5);
  scene.add(sun);
  const fill = new THREE.DirectionalLight(0xffffff, 0.6);
  fill.position.set(-3, 2, 1);
  scene.add(fill);

  const mat4 = (rows) => new THREE.Matrix4().set(...rows);
  const placed = (obj, rows) => {
    obj.matrixAutoUpdate = false;
    obj.matrix.copy(mat4(rows));
    return obj;
  };
  const bounds = new THREE.Box3(); // what the camera frames: the arm, the TSLs, the trace
  const scenery = new THREE.Box3(); // the obstacles, framed only when there is nothing else
  const labels = []; // {el, pos: Vector3}
  let dirty = true; // a frame is due (see frame())
  function label(text, pos, cls) {
    const el = document.createElement("div");
    el.className = "label " + (cls || "");
    el.textContent = text;
    $("labels").appendChild(el);
    const entry = { el, pos };
    labels.push(entry);
    return entry;
  }

  // ---- obstacles --------------------------------------------------------------------
  const obstacleGroup = new THREE.Group();
  scene.add(obstacleGroup);
  for (const ob of data.obstacles) {
    let geom;
    if (ob.type === "box") {
      geom = new THREE.BoxGeometry(ob.size[0], ob.size[1], ob.size[2]);
    } else {
      geom = new THREE.BufferGeometry();
      geom.setAttribute("position", new THREE.Float32BufferAttribute(ob.vertices.flat(), 3));
      geom.setIndex(ob.faces.flat());
      geom.computeVertexNormals();
    }
    const mesh = placed(new THREE.Mesh(geom, new THREE.MeshLambertMaterial({
      color: ob.type === "box" ? 0xc8a26b : 0x9aa7b4, transparent: true, opacity: ob.type === "box" ? 0.75 : 0.45,
      side: THREE.DoubleSide, forceSinglePass: true, depthWrite: false,
    })), ob.matrix);
    const edges = new THREE.LineSegments(new THREE.EdgesGeometry(geom, 30),
      new THREE.LineBasicMaterial({ color: 0x5a4a30, transparent: true, opacity: 0.5 }));
    mesh.add(edges);
    mesh.name = ob.name;
    mesh.userData.color = mesh.material.color.getHex();
    obstacleGroup.add(mesh);
    mesh.updateMatrixWorld(true);
    scenery.expandByObject(mesh);
  }

  // ---- TSLs: a frame and the position-tolerance sphere --------------------------------
  const tslGroup = new THREE.Group();
  scene.add(tslGroup);
  for (const tsl of data.tsls) {
    const g = placed(new THREE.Group(), tsl.matrix);
    g.add(new THREE.AxesHelper(tsl.has_orientation ? 0.08 : 0.04));
    const r = Math.max(tsl.position_tolerance, 0.002);
    g.add(new THREE.Mesh(new THREE.SphereGeometry(r, 24, 16), new THREE.MeshBasicMaterial({
      color: 0x22aa55, transparent: true, opacity: 0.35, depthWrite: false })));
    g.add(new THREE.Mesh(new THREE.SphereGeometry(r, 12, 8), new THREE.MeshBasicMaterial({
      color: 0x118844, wireframe: true, transparent: true, opacity: 0.6 })));
    tslGroup.add(g);
    const p = new THREE.Vector3().setFromMatrixPosition(g.matrix);
    bounds.expandByPoint(p);
    const at = p.clone().add(new THREE.Vector3(0, 0, 0.03));
    const same = labels.find((l) => l.tsl && l.pos.distanceTo(at) < 1e-6); // e.g. a return to the start
    if (same) same.el.textContent += `, ${tsl.index}`;
    else label(`TSL ${tsl.index}`, at, "tsl").tsl = true;
  }
  const grid = new THREE.GridHelper(4, 40, 0x8899aa, 0xc5ccd4); // 0.1 m cells
  grid.rotation.x = Math.PI / 2; // three's grid lies in x-z; the world's floor is x-y
  scene.add(grid);

  // ---- the arm: the reported design's, or a checked candidate's (showDesign) ------------
  const reportedRobot = data.urdf ? new URDFLoader().parse(data.urdf) : null;
  let robot = reportedRobot; // the arm shown, the only one in the scene
  let names = data.joint_names || [];
  let tslQ = data.tsls.map((tsl) => tsl.q); // the shown arm's joint values at each TSL
  if (robot) scene.add(robot);
  const reportedOnly = []; // what belongs to the reported design's motion: hidden for a candidate
  function pose(q) {
    dirty = true;
    if (!robot || !q) return;
    names.forEach((n, j) => robot.setJointValue(n, q[j]));
    robot.updateMatrixWorld(true);
  }

  // ---- process paths: the poses (dashed), the samples the synthesis saw, the followed trace --
  const PATH_COLOR = 0x1f5fd0, FOLLOW_COLOR = 0xf08c00;
  function dashes(pts, count) { // the polyline pts as LineSegments pairs: every other of `count` dashes
    let total = 0;
    for (let i = 1; i < pts.length; i++) total += pts[i].distanceTo(pts[i - 1]);
    const dash = Math.max(total / count, 1e-5), out = [];
    let s = 0; // arc length at pts[i - 1]
    for (let i = 1; i < pts.length; i++) {
      const a = pts[i - 1], b = pts[i], len = a.distanceTo(b);
      for (let u = 0; u < len;) {
        const k = Math.floor((s + u) / dash);
        const end = Math.max(Math.min(len, (k + 1) * dash - s), u + 1e-9);
        if (k % 2 === 0) out.push(a.clone().lerp(b, u / len), a.clone().lerp(b, Math.min(end, len) / len));
        u = end;
      }
      s += len;
    }
    return out;
  }
  const pathObjects = []; // per path {poses, samples, follow}: the drawn objects (tests)
  for (const pp of data.paths || []) {
    const pts = pp.poses.map((p) => new THREE.Vector3(...p));
    const poses = new THREE.LineSegments(new THREE.BufferGeometry().setFromPoints(dashes(pts, 120)),
      new THREE.LineBasicMaterial({ color: PATH_COLOR }));
    poses.renderOrder = 3; // over the followed trace: where they coincide, the trace shows between dashes
    poses.name = `path ${pp.index} poses`;
    scene.add(poses);
    const marks = new THREE.Group();
    const dot = new THREE.MeshBasicMaterial({ color: PATH_COLOR, transparent: true, opacity: 0.8, depthWrite: false });
    for (const smp of pp.samples) {
      const g = placed(new THREE.Group(), smp.matrix);
      g.add(new THREE.Mesh(new THREE.SphereGeometry(0.005, 12, 8), dot));
      if (smp.has_orientation) g.add(new THREE.AxesHelper(0.025));
      marks.add(g);
    }
    scene.add(marks);
    let follow = null;
    if (pp.follow && pp.follow.trace.length > 1) {
      follow = new THREE.Line(new THREE.BufferGeometry().setFromPoints(pp.follow.trace.map((p) => new THREE.Vector3(...p))),
        new THREE.LineBasicMaterial({ color: FOLLOW_COLOR }));
      follow.renderOrder = 2;
      follow.name = `path ${pp.index} followed`;
      scene.add(follow);
      reportedOnly.push(follow);
    }
    pts.forEach((p) => bounds.expandByPoint(p));
    const name = pp.name ? ` (${pp.name})` : "";
    const dev = pp.follow ? `, followed within ${pp.follow.max_position_error_mm.toPrecision(2)} mm` : "";
    label(`path ${pp.index}${name}: ${pts.length} poses${dev}`, pts[0].clone().add(new THREE.Vector3(0, 0, 0.03)), "path");
    pathObjects.push({ poses, samples: marks, follow });
  }

  // ---- path: tool trace, least clearance ----------------------------------------------
  const path = data.path;
  const T = path ? path.t[path.t.length - 1] : 0;
  if (path && path.trace.length > 1) { // the planned moves' trace (a followed path's is drawn above)
    const followed = (i) => (path.followed_states || []).some(([a, b]) => a <= i && i + 1 <= b);
    const pairs = [];
    for (let i = 0; i + 1 < path.trace.length; i++) {
      if (!followed(i)) pairs.push(new THREE.Vector3(...path.trace[i]), new THREE.Vector3(...path.trace[i + 1]));
    }
    const g = new THREE.BufferGeometry().setFromPoints(pairs);
    const trace = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0xd0206a }));
    scene.add(trace);
    reportedOnly.push(trace);
    path.trace.forEach((p) => bounds.expandByPoint(new THREE.Vector3(...p)));
  }
  const lc = data.least_clearance;
  if (lc) {
    const a = new THREE.Vector3(...lc.on_arm), b = new THREE.Vector3(...lc.on_obstacle);
    // transparent (opacity 1) so that it is drawn after the translucent obstacles, on top
    const red = new THREE.MeshBasicMaterial({ color: 0xe02020, depthTest: false, transparent: true });
    const mark = (m) => { m.renderOrder = 10; scene.add(m); reportedOnly.push(m); return m; };
    for (const p of [a, b]) mark(new THREE.Mesh(new THREE.SphereGeometry(0.012, 16, 12), red)).position.copy(p);
    const len = a.distanceTo(b);
    if (len > 1e-6) { // a rod from the arm's witness point to the obstacle's (GL lines are 1 px wide)
      const rod = mark(new THREE.Mesh(new THREE.CylinderGeometry(0.004, 0.004, len, 8), red));
      rod.position.copy(a).lerp(b, 0.5);
      rod.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), b.clone().sub(a).normalize());
    }
    const where = lc.t === null ? `at ${lc.where || "TSL " + lc.tsl}` : `at t = ${lc.t.toFixed(2)} s`;
    label(`least clearance ${(1e3 * lc.value).toFixed(1)} mm (δ ${(1e3 * data.safety_margin).toFixed(1)} mm)\n` +
          `${lc.what} ↔ ${lc.obstacle}, ${where}`, b.clone(), "least");
    Object.assign(labels[labels.length - 1], { above: true, reportedOnly: true });
  }

  // ---- controls: pose selector, play/pause, scrubber ------------------------------------
  const select = $("pose"), playBtn = $("play"), scrub = $("scrub"), clock = $("clock");
  if (path) select.add(new Option("planned path (animated)", "path"));
  data.tsls.forEach((tsl) => select.add(new Option(`arm at TSL ${tsl.index}`, String(tsl.index))));
  for (const pp of data.paths || []) { // the reported design's motion and poses along each path
    if (pp.follow && path) select.add(new Option(`path ${pp.index}: start of its follow`, `t:${pp.follow.t0}`));
    pp.samples.forEach((smp) => select.add(new Option(`arm at path ${pp.index} pose ${smp.pose} (a sample)`, `row:${smp.row}`)));
  }
  const rowQ = [], rowName = [];
  (data.paths || []).forEach((pp) => pp.samples.forEach((smp) => {
    rowQ[smp.row] = smp.q;
    rowName[smp.row] = `path ${pp.index} pose ${smp.pose}`;
  }));
  if (lc && lc.t !== null) select.add(new Option("least clearance", "least"));
  const state = { t: 0, playing: false, mode: path ? "path" : "tsl", tsl: 0, last: null, frames: 0,
                  design: "reported" };

  function qAt(t) {
    const ts = path.t;
    let lo = 0, hi = ts.length - 1;
    if (t <= ts[0]) return path.q[0];
    if (t >= ts[hi]) return path.q[hi];
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (ts[mid] <= t) lo = mid; else hi = mid;
    }
    const f = ts[hi] > ts[lo] ? (t - ts[lo]) / (ts[hi] - ts[lo]) : 0;
    return path.q[lo].map((v, j) => v + f * (path.q[hi][j] - v));
  }
  function setTime(t) {
    state.mode = "path";
    state.t = Math.min(Math.max(t, 0), T);
    pose(qAt(state.t));
    scrub.value = String(T > 0 ? Math.round(1000 * state.t / T) : 0);
    clock.textContent = `t = ${state.t.toFixed(2)} / ${T.toFixed(2)} s`;
  }
  function showTsl(k) {
    pause();
    state.mode = "tsl";
    state.tsl = k;
    pose(tslQ[k]);
    clock.textContent = tslQ[k] ? `TSL ${k}` : `TSL ${k}: no joint values`;
  }
  function showRow(r) { // the reported arm at row r of the task (a path sample)
    pause();
    state.mode = "tsl";
    pose(rowQ[r]);
    const name = rowName[r] || `row ${r}`;
    clock.textContent = rowQ[r] ? name : `${name}: no joint values`;
  }
  function play() {
    if (!path || state.design !== "reported") return;
    if (state.mode !== "path") { select.value = "path"; setTime(0); }
    if (state.t >= T) setTime(0);
    state.playing = true;
    state.last = null;
    playBtn.textContent = "❚❚ pause";
  }
  function pause() {
    state.playing = false;
    playBtn.textContent = "▶ play";
  }
  playBtn.onclick = () => (state.playing ? pause() : play());
  scrub.oninput = () => { pause(); select.value = "path"; setTime(T * Number(scrub.value) / 1000); };
  select.onchange = () => {
    if (select.value === "path") setTime(state.t);
    else if (select.value === "least") { pause(); setTime(lc.t); select.value = "least"; }
    else if (select.value.startsWith("t:")) { const v = select.value; pause(); setTime(Number(v.slice(2))); select.value = v; }
    else if (select.value.startsWith("row:")) showRow(Number(select.value.slice(4)));
    else showTsl(Number(select.value));
  };
  if (!path) {
    playBtn.disabled = true;
    scrub.disabled = true;
  }
  // the designs the search checked, side by side (result.json's candidates); each one with an
  // arm can be shown (its own URDF at its TSL joint values), the reported one with its motion
  const rows = data.candidates || [];
  const body = $("candidates").tBodies[0], designSelect = $("design");
  const num = (v, d) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));
  const reportedRow = rows.find((c) => c.reported);
  const keyOf = (c) => (c.reported ? "reported" : String(c.index));
  if (robot && !reportedRow) designSelect.add(new Option("the reported design", "reported"));
  rows.forEach((c) => {
    const tr = body.insertRow();
    tr.className = [c.outcome === "reported" ? "reported" : "", c.selectable ? "pick" : "noarm"].join(" ").trim();
    tr.dataset.key = keyOf(c);
    tr.title = c.selectable ? "show this design's arm" : "no arm to show";
    [c.index, c.dof, c.source, c.units || "-", num(c.mass_kg, 2), num(c.least_clearance_mm, 2),
     num(c.cycle_time_s, 2), c.outcome].forEach((v) => { tr.insertCell().textContent = String(v); });
    if (c.selectable) tr.onclick = () => showDesign(keyOf(c));
    const opt = new Option(`#${c.index}: ${c.dof}-DoF ${c.units || "-"}, ${c.source}, ${c.outcome}`, keyOf(c));
    opt.disabled = !c.selectable;
    designSelect.add(opt);
  });
  $("designs").hidden = rows.length === 0;
  $("design-row").hidden = rows.filter((c) => c.selectable).length < 2;
  designSelect.value = "reported";
  designSelect.onchange = () => showDesign(designSelect.value);

  function describe(c) { // the status line and notes of a candidate that is not the reported design
    const mm = c.least_clearance_mm === null ? "" :
      `; least clearance ${c.least_clearance_mm.toFixed(2)} mm (δ ${(1e3 * data.safety_margin).toFixed(1)} mm)`;
    const summary = `design ${c.index} of ${rows.length} checked, not reported: ${c.dof}-DoF arm ${c.units || ""} ` +
                    `from the ${c.source}, ${num(c.mass_kg, 3)} kg${mm}`;
    const at = c.failed_tsl === null ? "" : `, first at TSL ${c.failed_tsl}, where it fails`;
    const notes = [c.reason ? `fails ${c.reason}` : c.outcome,
                   `shown at its TSL joint values as checked${at} (only the reported design's motion is kept)`];
    if (robot && reportedRow) notes.push(`design ${reportedRow.index} is the reported one`);
    return { summary, notes };
  }
  function showDesign(key) {
    key = String(key);
    const c = key === "reported" ? null : rows.find((r) => String(r.index) === key);
    if (key === "reported" ? !reportedRobot : !c || !c.selectable) return false;
    pause();
    if (robot) scene.remove(robot);
    if (c) {
      c.robot = c.robot || new URDFLoader().parse(c.urdf);
      [robot, names, tslQ] = [c.robot, c.joint_names, c.q || []];
    } else {
      [robot, names, tslQ] = [reportedRobot, data.joint_names || [], data.tsls.map((tsl) => tsl.q)];
    }
    scene.add(robot);
    state.design = key;
    reportedOnly.forEach((o) => (o.visible = !c));
    obstacleGroup.children.forEach((m, k) => // the obstacles the failing check names, in red
      m.material.color.setHex(c && c.failed_obstacles.includes(k) ? 0xe04040 : m.userData.color));
    for (const opt of select.options) {
      opt.disabled = !!c && (opt.value === "path" || opt.value === "least" || /^(t|row):/.test(opt.value));
    }
    playBtn.disabled = scrub.disabled = !!c || !path;
    const text = c ? describe(c) : { summary: data.summary, notes: data.notes };
    $("status").textContent = text.summary;
    $("notes").textContent = text.notes.join("\n");
    for (const tr of body.rows) tr.classList.toggle("shown", tr.dataset.key === key && rows.length > 1);
    designSelect.value = key;
    if (!c && path) { select.value = "path"; setTime(state.t); }
    else {
      const k = c && c.failed_tsl !== null && c.failed_tsl < tslQ.length ? c.failed_tsl : state.mode === "tsl" ? state.tsl : 0;
      select.value = String(k);
      showTsl(k);
    }
    return true;
  }
  $("status").textContent = data.summary;
  if (data.notes.length) $("notes").textContent = data.notes.join("\n");
  for (const tr of body.rows) tr.classList.toggle("shown", tr.dataset.key === "reported" && rows.length > 1);

  // ---- camera, resize, loop -----------------------------------------------------------
  if (path) setTime(0);
  else showTsl(0);
  if (robot) bounds.expandByObject(robot);
  if (bounds.isEmpty()) bounds.copy(scenery);
  if (bounds.isEmpty()) bounds.setFromCenterAndSize(new THREE.Vector3(), new THREE.Vector3(1, 1, 1));
  const center = bounds.getCenter(new THREE.Vector3());
  const radius = Math.max(bounds.getSize(new THREE.Vector3()).length() / 2, 0.2);

  // world axes at the origin with a scale: a round length near the scene's size, its tips
  // labelled, the grid's cell size in the help line
  const axisLength = [0.05, 0.1, 0.2, 0.25, 0.5, 1, 2].find((s) => s >= radius * 0.4) || 2;
  const axes = new THREE.AxesHelper(axisLength);
  axes.name = "world-axes";
  scene.add(axes);
  const axisLabels = ["x", "y", "z"].map((n, i) => {
    const tip = new THREE.Vector3().setComponent(i, axisLength * 1.08);
    return label(i === 0 ? `x (${axisLength} m)` : n, tip, "axis");
  });
  $("help").textContent += ` · axes at the world origin, ${axisLength} m long · grid: 0.1 m cells`;

  // the camera starts outside every obstacle (its world box): the first of a few directions
  // around the scene from which it is, stepping back while none is
  const obstacleBoxes = obstacleGroup.children.map((m) => new THREE.Box3().setFromObject(m));
  const inside = (p) => obstacleBoxes.some((b) => b.containsPoint(p));
  const directions = [[1.0, -1.3, 0.8], [-1.0, -1.3, 0.8], [1.0, 1.3, 0.8], [-1.0, 1.3, 0.8], [0.3, -0.4, 1.6],
                      [1.6, 0.2, 0.6], [-1.6, 0.2, 0.6], [0.2, 1.6, 0.6]].map((d) => new THREE.Vector3(...d).normalize());
  function fit() {
    let dist = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2)) * 1.1;
    let eye = null;
    for (let step = 0; step < 12 && eye === null; step++, dist *= 1.25) {
      const d = directions.find((v) => !inside(center.clone().addScaledVector(v, dist)));
      if (d) eye = center.clone().addScaledVector(d, dist);
    }
    camera.position.copy(eye || center.clone().addScaledVector(directions[0], dist));
    camera.far = Math.max(100, 4 * camera.position.distanceTo(center));
    camera.updateProjectionMatrix();
    controls.target.copy(center);
    controls.update();
  }
  function resize() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
  window.addEventListener("resize", resize);
  resize();
  fit();
  const proj = new THREE.Vector3();
  // labels beside their points; the least-clearance one first, then in order, each moved
  // down (or, past the bottom, up) in steps of its height until it overlaps none placed before
  const placedRects = [];
  function placeLabels() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    placedRects.length = 0;
    const order = labels.filter((l) => l.above).concat(labels.filter((l) => !l.above));
    for (const { el, pos, above, reportedOnly: motionOnly } of order) {
      proj.copy(pos).project(camera);
      const hidden = (motionOnly && state.design !== "reported") || proj.z > 1 || Math.abs(proj.x) > 1.1 ||
                     Math.abs(proj.y) > 1.1;
      el.style.display = hidden ? "none" : "block";
      if (hidden) continue;
      const bw = el.offsetWidth, bh = el.offsetHeight;
      const x = ((proj.x + 1) / 2) * w + 10;
      let y = ((1 - proj.y) / 2) * h + 6 - (above ? bh + 12 : 0); // beside the point
      const hits = (yy) => placedRects.some((r) => x < r.x + r.w && r.x < x + bw && yy < r.y + r.h && r.y < yy + bh);
      for (let k = 1; hits(y) && k < 40; k++) y += (k % 2 ? 1 : -1) * k * (bh + 2); // alternate below, above
      placedRects.push({ x, y, w: bw, h: bh, text: el.textContent });
      el.style.transform = `translate(${x}px, ${y}px)`;
    }
  }
  // frames are drawn on demand: while playing, or after a camera or pose change
  controls.addEventListener("change", () => (dirty = true));
  window.addEventListener("resize", () => (dirty = true));
  function frame(now) {
    if (state.playing) {
      if (state.last !== null) {
        const t = state.t + (now - state.last) / 1000;
        setTime(t > T ? 0 : t);
      }
      state.last = now;
    }
    if (dirty || state.playing) {
      dirty = false;
      renderer.render(scene, camera);
      placeLabels();
      state.frames++;
    }
    requestAnimationFrame(frame);
  }

  // the share of the canvas the arm covers, from a render of the arm alone
  function armPixelFraction() {
    if (!robot) return 0;
    const size = renderer.getDrawingBufferSize(new THREE.Vector2());
    const w = size.x, h = size.y;
    const rt = new THREE.WebGLRenderTarget(w, h);
    const shown = scene.children.filter((o) => o !== robot && o.visible);
    shown.forEach((o) => (o.visible = false));
    const bg = scene.background;
    scene.background = new THREE.Color(0x000000);
    scene.overrideMaterial = new THREE.MeshBasicMaterial({ color: 0xffffff });
    renderer.setRenderTarget(rt);
    renderer.render(scene, camera);
    const px = new Uint8Array(w * h * 4);
    renderer.readRenderTargetPixels(rt, 0, 0, w, h, px);
    renderer.setRenderTarget(null);
    scene.overrideMaterial = null;
    scene.background = bg;
    shown.forEach((o) => (o.visible = true));
    rt.dispose();
    let lit = 0;
    for (let i = 0; i < px.length; i += 4) if (px[i] > 127) lit++;
    return lit / (w * h);
  }

  // the shown arm's tool frame in the world (the URDF's link "tool", prefixed or not)
  function toolPosition() {
    const tool = robot && Object.values(robot.links).find((l) => /(^|_)tool$/.test(l.name));
    return tool ? tool.getWorldPosition(new THREE.Vector3()).toArray() : null;
  }

  if (path && !/[?&]still\b/.test(location.search)) play();
  else select.value = path ? "path" : "0";
  requestAnimationFrame(frame);
  window.modsynthViewer = {
    ready: true, data, scene, play, pause, setTime, showTsl, showRow, showDesign, armPixelFraction, pathObjects,
    renderMs: () => { const t0 = performance.now(); renderer.render(scene, camera);
                      renderer.getContext().finish(); return performance.now() - t0; },
    state: () => ({ t: state.t, duration: T, playing: state.playing, mode: state.mode,
                    scrubber: Number(scrub.value), robot: !!robot, frames: state.frames, software,
                    design: state.design, tsl: state.tsl, joints: names.slice(), tool: toolPosition(),
                    camera: camera.position.toArray(), target: controls.target.toArray(), axisLength,
                    labels: placedRects.map((r) => ({ ...r })) }),
  };
})();
