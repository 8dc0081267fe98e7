"use strict";

/*
 * The teaching page: polls the learner (/api/state), draws the table seen from above, lets the person compose
 * a movement with sliders, previews it (/api/preview) and answers the pending request (/api/answer).
 *
 * Geometry. An outcome (angle a, distance d) is polar from the shoulder, as the physics computes it from the
 * ball's rest position (x, y): a = atan2(y, x), d = hypot(x, y), the arm at rest lying along +x. So the point
 * of the table is (d cos a, d sin a): tablePoint(). The canvas puts the shoulder at its centre and turns the
 * table a quarter turn, so that straight ahead (+x) points up and +y (positive angles, counter-clockwise)
 * points left: canvasPoint(). A rotation, never a mirror: angles keep their sense on the screen.
 *
 * Dragging. Pressing on the table and dragging sets the sliders to a place whose hand ends at the pointer:
 * solveArm() (the inverse of postureFromAngles() within the joints' limits), snapped to the sliders' grid by
 * placePolicy(); the dashed end posture follows the pointer.
 */
(() => {
  const POLL_MS = 700;
  const RETRY_MS = 1500;
  const OVER_POLL_MS = 3000;
  const MAX_DOTS = 5000;
  const KIND_COLOURS = { throw: "#d9660b", place: "#1f6fb8" };
  const GOAL_COLOUR = "#c2185b";
  const ARM_COLOUR = "#2b2f36";
  const GHOST_COLOUR = "#6d7480";
  const SLIDER_GRID = 100; // slider positions per unit: a step of 0.01
  const IK_DIRECTIONS = 180; // directions of the hand's link tried by solveArm (2 degrees apart)
  const IK_CHANGE_COST = 1e-4; // m per rad of joint change: among the postures that reach, the nearest one
  const OUT_OF_REACH = 0.01; // m between the hand and the pointer from which the page says so

  const $ = (id) => document.getElementById(id);

  const page = {
    world: null,
    since: 0,
    dots: [],
    status: "running",
    movements: 0,
    pending: null,
    requestId: null,
    requests: [],
    preview: null,
    anim: null,
    busy: false,
    lost: false,
    view: null, // the last drawing's canvasPoint() view
    drag: null, // while the hand is dragged: { id (the pointer), target (table point), miss (m) }
  };

  // ----- talking to the server ---------------------------------------------------------------------------
  async function api(path, body) {
    const init = { cache: "no-store" };
    if (body !== undefined) {
      init.method = "POST";
      init.headers = { "Content-Type": "application/json" };
      init.body = JSON.stringify(body);
    }
    let resp;
    try {
      resp = await fetch(path, init);
    } catch (err) {
      throw new Error("cannot reach the learner: is sgim-repro teach still running?");
    }
    let data = null;
    try {
      data = await resp.json();
    } catch (err) {
      data = null;
    }
    if (!resp.ok) {
      const why = data && typeof data.error === "string" ? data.error : `the server answered HTTP ${resp.status}`;
      throw new Error(why);
    }
    if (data === null || typeof data !== "object") throw new Error("the server's answer was not JSON");
    return data;
  }

  function oneLine(text) {
    return String(text).replace(/\s+/g, " ").trim().slice(0, 400);
  }

  function showError(text) {
    $("error").textContent = text ? oneLine(text) : "";
  }

  // ----- geometry ----------------------------------------------------------------------------------------
  function isPolar(space) {
    return (
      !!space &&
      space.labels.length === 2 &&
      space.labels[0].startsWith("angle") &&
      space.labels[1].startsWith("distance")
    );
  }

  function spaceOf(kind) {
    return page.world ? page.world.spaces.find((s) => s.name === kind) : undefined;
  }

  function tablePoint(angle, distance) {
    return [distance * Math.cos(angle), distance * Math.sin(angle)];
  }

  function canvasPoint(view, p) {
    return [view.cx - view.scale * p[1], view.cy - view.scale * p[0]];
  }

  // the inverse of canvasPoint()
  function tableFromCanvas(view, c) {
    return [(view.cy - c[1]) / view.scale, (view.cx - c[0]) / view.scale];
  }

  function reach() {
    return page.world.arm.link_lengths.reduce((a, b) => a + b, 0);
  }

  function goalPoint() {
    const p = page.pending;
    if (!p || p.request !== "mimicry" || !isPolar(spaceOf(p.kind))) return null;
    return tablePoint(p.goal[0], p.goal[1]);
  }

  function postureFromAngles(angles) {
    const pts = [[0, 0]];
    let a = 0;
    page.world.arm.link_lengths.forEach((length, j) => {
      a += angles[j];
      const last = pts[pts.length - 1];
      pts.push([last[0] + length * Math.cos(a), last[1] + length * Math.sin(a)]);
    });
    return pts;
  }

  // the joint angles (rad, each relative to the previous link) of the end posture of a policy, as the body
  // executes it: a mirrored body turns each joint the other way
  function endAngles(policy) {
    const arm = page.world.arm;
    const sign = arm.mirror ? -1 : 1;
    return arm.angle_limits.map((lim, j) => sign * lim * policy[3 * j + 1]);
  }

  function endPosture(policy) {
    return postureFromAngles(endAngles(policy));
  }

  function handOf(posture) {
    return posture[posture.length - 1];
  }

  function lerp(a, b, u) {
    return a + (b - a) * u;
  }

  // the entry of `values` at time t (linear between samples, held after the last)
  function sampleAt(times, values, t, mix) {
    if (!times.length) return null;
    if (t <= times[0]) return values[0];
    const n = times.length - 1;
    if (t >= times[n]) return values[n];
    let lo = 0;
    let hi = n;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= t) lo = mid;
      else hi = mid;
    }
    const u = (t - times[lo]) / (times[hi] - times[lo] || 1);
    return mix(values[lo], values[hi], u);
  }

  const mixPoint = (p, q, u) => [lerp(p[0], q[0], u), lerp(p[1], q[1], u)];
  const mixPosture = (p, q, u) => p.map((pt, i) => mixPoint(pt, q[i], u));

  function traceEnd(trace) {
    const a = trace.times.length ? trace.times[trace.times.length - 1] : 0;
    const b = trace.ball_times.length ? trace.ball_times[trace.ball_times.length - 1] : 0;
    return Math.max(a, b);
  }

  function distanceTo(p, q) {
    return Math.hypot(p[0] - q[0], p[1] - q[1]);
  }

  function viewRadius() {
    const world = page.world;
    const r0 = reach() * 1.2;
    const polar = world.spaces.filter(isPolar);
    const farthest = polar.length ? Math.max(...polar.map((s) => s.high[1])) : r0;
    if ($("whole-table").checked) return Math.max(r0, farthest * 1.03);
    let r = r0;
    const goal = goalPoint();
    if (goal) r = Math.max(r, Math.hypot(goal[0], goal[1]) * 1.15);
    if (page.preview && page.preview.trace) {
      for (const b of page.preview.trace.ball) r = Math.max(r, Math.hypot(b[0], b[1]) * 1.1);
    }
    return r;
  }

  function niceStep(r) {
    for (const step of [0.25, 0.5, 1, 2, 5]) if (r / step <= 5) return step;
    return 10;
  }

  // ----- words -------------------------------------------------------------------------------------------
  function angleWords(angle) {
    const deg = (angle * 180) / Math.PI;
    if (Math.abs(deg) < 0.5) return "straight ahead";
    return `${Math.abs(deg).toFixed(0)}° to the ${deg > 0 ? "left" : "right"}`;
  }

  function whereWords(kind, value) {
    const space = spaceOf(kind);
    if (isPolar(space)) return `${value[1].toFixed(2)} m from the shoulder, ${angleWords(value[0])}`;
    const labels = space ? space.labels : value.map((_, i) => `x${i}`);
    return value.map((v, i) => `${labels[i]} = ${Number(v).toFixed(3)}`).join(", ");
  }

  function article(kind) {
    return /^[aeiou]/i.test(kind) ? "an" : "a";
  }

  function goalDistance(kind, value) {
    const p = page.pending;
    if (!p || p.request !== "mimicry") return null;
    const space = spaceOf(p.kind);
    if (isPolar(space) && isPolar(spaceOf(kind))) {
      return distanceTo(tablePoint(value[0], value[1]), tablePoint(p.goal[0], p.goal[1]));
    }
    if (value.length !== p.goal.length) return null;
    return Math.hypot(...value.map((v, i) => v - p.goal[i]));
  }

  // ----- the controls ------------------------------------------------------------------------------------
  function sliders() {
    return page.world ? page.world.parameters.map((p) => $(`slider-${p.index}`)) : [];
  }

  function readPolicy() {
    return sliders().map((s) => Number(s.value));
  }

  function setPolicy(values) {
    sliders().forEach((s, i) => {
      s.value = String(values[i]);
    });
    policyChanged();
  }

  function samePolicy(a, b) {
    return !!a && !!b && a.length === b.length && a.every((v, i) => v === b[i]);
  }

  function buildControls() {
    const box = $("sliders");
    box.textContent = "";
    for (const group of page.world.groups) {
      const set = document.createElement("fieldset");
      const legend = document.createElement("legend");
      legend.textContent = group.name;
      set.appendChild(legend);
      for (const index of group.parameters) {
        const param = page.world.parameters[index];
        const row = document.createElement("div");
        row.className = "slider";
        row.title = param.hint || param.label;
        const label = document.createElement("label");
        label.htmlFor = `slider-${index}`;
        label.textContent = param.label.startsWith(`${group.name} `)
          ? param.label.slice(group.name.length + 1)
          : param.label;
        const input = document.createElement("input");
        const step = String(1 / SLIDER_GRID);
        Object.assign(input, { type: "range", id: `slider-${index}`, min: "-1", max: "1", step, value: "0" });
        input.setAttribute("aria-label", param.label);
        const out = document.createElement("output");
        out.id = `value-${index}`;
        out.htmlFor = input.id;
        out.textContent = "0.00";
        input.addEventListener("input", policyChanged);
        row.append(label, input, out);
        set.appendChild(row);
      }
      box.appendChild(set);
    }
    const tips = $("tips");
    tips.textContent = "";
    for (const tip of page.world.tips || []) {
      const li = document.createElement("li");
      li.textContent = tip;
      tips.appendChild(li);
    }
  }

  function policyChanged() {
    sliders().forEach((s, i) => {
      $(`value-${i}`).textContent = Number(s.value).toFixed(2);
    });
    renderButtons();
    if (!page.anim) draw();
  }

  function renderButtons() {
    const open = !!page.pending && page.status === "running";
    for (const id of ["preview", "submit", "skip"]) $(id).disabled = !open || page.busy;
    let note = "";
    if (open) {
      const previewed = page.preview && samePolicy(page.preview.policy, readPolicy());
      if (previewed) note = "Submit sends the movement you previewed.";
      else if (page.preview) note = "The sliders changed since the preview: Submit sends them as they are now.";
      else note = "Submit sends the sliders as they are (not previewed yet).";
    }
    $("submit-note").textContent = note;
  }

  function setBusy(busy) {
    page.busy = busy;
    renderButtons();
  }

  // ----- dragging the hand: a place where the pointer is -------------------------------------------------
  const clamp = (v, lo, hi) => Math.min(Math.max(v, lo), hi);
  const wrapAngle = (a) => Math.atan2(Math.sin(a), Math.cos(a));

  function canDrag() {
    const arm = page.world && page.world.arm;
    return !!arm && arm.link_lengths.length === 3 && page.world.parameters.length === 10;
  }

  // Inverse kinematics: joint angles (rad, each relative to the previous link, within the limits) whose hand
  // comes nearest `target`, and of those the nearest to `current`. The arm is redundant: the direction of the
  // hand's link on the table is tried every 2 degrees; it puts the wrist one link short of the target, and the
  // shoulder and elbow are the two-link solution to the wrist (both bends), stretched towards it when it is out
  // of their reach. Angles beyond a limit are clamped and the hand recomputed with postureFromAngles(), so a
  // posture that misses the target wins only when none reaches it (out of reach: the arm stretches towards it).
  function solveArm(target, current) {
    const [l1, l2, l3] = page.world.arm.link_lengths;
    const limits = page.world.arm.angle_limits;
    let best = null;
    for (let i = 0; i < IK_DIRECTIONS; i++) {
      const hand = -Math.PI + (2 * Math.PI * i) / IK_DIRECTIONS;
      const wx = target[0] - l3 * Math.cos(hand);
      const wy = target[1] - l3 * Math.sin(hand);
      const r = clamp(Math.hypot(wx, wy), Math.abs(l1 - l2), l1 + l2);
      const bend = Math.acos(clamp((r * r - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1, 1));
      for (const elbow of [bend, -bend]) {
        const shoulder = Math.atan2(wy, wx) - Math.atan2(l2 * Math.sin(elbow), l1 + l2 * Math.cos(elbow));
        const angles = [shoulder, elbow, hand - shoulder - elbow].map((a, j) =>
          clamp(wrapAngle(a), -limits[j], limits[j]),
        );
        const miss = distanceTo(handOf(postureFromAngles(angles)), target);
        const change = angles.reduce((sum, a, j) => sum + Math.abs(a - current[j]), 0);
        const cost = miss + IK_CHANGE_COST * change;
        if (!best || cost < best.cost) best = { cost, angles };
      }
    }
    return best.angles;
  }

  // half a number of slider steps, rounded away from 0 (the same for a joint and its mirror image)
  function halfSteps(n) {
    return Math.sign(n) * Math.round(Math.abs(n) / 2);
  }

  // The sliders of a place whose hand ends at `target` (or as near as the arm gets): the end angles of
  // solveArm() on the sliders' grid (the best of the 27 grid postures around them, measured with endPosture(),
  // the ghost arm's own geometry), each mid-way angle half its end angle, the end speeds 0 and the release at
  // the end of the movement. Returns { policy, miss: the distance (m) from the hand to the target }.
  function placePolicy(target) {
    const arm = page.world.arm;
    const sign = arm.mirror ? -1 : 1;
    const angles = solveArm(target, endAngles(readPolicy()));
    const near = angles.map((a, j) => Math.round((a / (sign * arm.angle_limits[j])) * SLIDER_GRID));
    const release = clamp(Math.ceil(arm.release_at_end * SLIDER_GRID - 1e-9), -SLIDER_GRID, SLIDER_GRID) / SLIDER_GRID;
    let best = null;
    for (let k = 0; k < 27; k++) {
      const steps = near.map((n, j) => clamp(n + (Math.floor(k / 3 ** j) % 3) - 1, -SLIDER_GRID, SLIDER_GRID));
      const policy = [];
      for (const n of steps) policy.push(halfSteps(n) / SLIDER_GRID, n / SLIDER_GRID, 0);
      policy.push(release);
      const miss = distanceTo(handOf(endPosture(policy)), target);
      if (!best || miss < best.miss) best = { policy, miss };
    }
    return best;
  }

  // the pointer in the canvas's drawing coordinates (inside its border)
  function pointerOnCanvas(event) {
    const canvas = $("table");
    const rect = canvas.getBoundingClientRect();
    return [event.clientX - rect.left - canvas.clientLeft, event.clientY - rect.top - canvas.clientTop];
  }

  function dragTo(event) {
    const target = tableFromCanvas(page.view, pointerOnCanvas(event));
    const { policy, miss } = placePolicy(target);
    page.drag.target = target;
    page.drag.miss = miss;
    setPolicy(policy);
  }

  function onPointerDown(event) {
    if (!canDrag() || !page.view || page.drag || event.button !== 0) return;
    event.preventDefault();
    const canvas = $("table");
    canvas.setPointerCapture(event.pointerId);
    page.anim = null; // a preview's animation gives way: its last frame is drawn under the dragged arm
    page.drag = { id: event.pointerId, target: null, miss: 0 };
    canvas.dataset.dragging = "1";
    dragTo(event);
  }

  function onPointerMove(event) {
    if (page.drag && event.pointerId === page.drag.id) dragTo(event);
  }

  function onPointerUp(event) {
    if (!page.drag || event.pointerId !== page.drag.id) return;
    page.drag = null;
    $("table").dataset.dragging = "0";
    if (!page.anim) draw();
  }

  // ----- the state from the learner ----------------------------------------------------------------------
  function absorb(s) {
    const first = s.outcomes_from;
    for (const [kind, value] of s.outcomes) {
      if (isPolar(spaceOf(kind))) page.dots.push([kind, ...tablePoint(value[0], value[1])]);
    }
    if (page.dots.length > MAX_DOTS) page.dots.splice(0, page.dots.length - MAX_DOTS);
    page.since = first + s.outcomes.length;
    page.status = s.status;
    page.movements = s.movements;
    page.requests = s.requests || [];
    const id = s.pending ? s.pending.request_id : null;
    if (id !== page.requestId) {
      page.requestId = id;
      page.preview = null;
      page.anim = null;
      const outcome = $("outcome");
      if (!outcome.classList.contains("sent")) outcome.textContent = "";
      showError("");
    }
    page.pending = s.pending;
    renderText();
    if (!page.anim) draw();
  }

  function renderText() {
    const status = $("status");
    const over = page.status !== "running";
    status.className = `status${over ? " over" : page.lost ? " lost" : ""}`;
    if (over) status.textContent = `The run is over (${page.status}): you can close this page.`;
    else if (page.lost) status.textContent = "Cannot reach the learner (retrying): is sgim-repro teach still running?";
    else status.textContent = `The learner is running: ${page.movements} movements so far.`;

    const words = $("request-words");
    const p = page.pending;
    words.dataset.requestId = p ? String(p.request_id) : "";
    $("request-words").parentElement.classList.toggle("idle", !p);
    let goalText = "";
    let waiting = "";
    if (over) words.textContent = "The run is over";
    else if (!p) words.textContent = "No request pending: the learner is exploring on its own";
    else {
      words.textContent = p.words;
      if (p.request === "mimicry") {
        const mark = isPolar(spaceOf(p.kind)) ? " (the pink ring on the table)" : "";
        goalText = `Goal: ${article(p.kind)} ${p.kind}, ${whereWords(p.kind, p.goal)}${mark}.`;
      } else if (p.request === "emulation") {
        goalText = `Any ${p.kind} will do: the shaded ${p.kind} area shows where one can stop.`;
      } else {
        goalText = "Anything you like.";
      }
      const previews = p.previews === 1 ? "1 preview" : `${p.previews} previews`;
      const limit = Number.isFinite(p.timeout) ? `after ${Math.round(p.timeout)} s` : "never";
      waiting = `Waiting for you for ${Math.round(p.waiting)} s (${previews}); the learner goes on without you ${limit}.`;
    }
    $("request-goal").textContent = goalText;
    $("waiting").textContent = waiting;

    const list = $("requests");
    list.textContent = "";
    const recent = page.requests.slice(-6).reverse();
    if (!recent.length) {
      const li = document.createElement("li");
      li.className = "none";
      li.textContent = "none yet";
      list.appendChild(li);
    }
    for (const r of recent) {
      const li = document.createElement("li");
      li.textContent = `#${r.request_id} ${r.request}: ${r.answer}`;
      list.appendChild(li);
    }
    renderButtons();
  }

  async function poll() {
    let wait = POLL_MS;
    try {
      const s = await api(`/api/state?since=${page.since}`);
      page.lost = false;
      absorb(s);
      if (page.status !== "running") wait = OVER_POLL_MS;
    } catch (err) {
      page.lost = true;
      wait = RETRY_MS;
      renderText();
    }
    setTimeout(poll, wait);
  }

  // ----- preview, submit, skip ---------------------------------------------------------------------------
  function outcomeWords(kind, value) {
    let text = `${article(kind)} ${kind}: the ball stopped ${whereWords(kind, value)}`;
    const d = goalDistance(kind, value);
    const p = page.pending;
    if (d !== null) {
      text += `, ${d.toFixed(2)} ${isPolar(spaceOf(kind)) ? "m " : ""}from the goal`;
      if (kind !== p.kind) text += ` (but the goal asks for ${article(p.kind)} ${p.kind})`;
    } else if (p && p.request === "emulation" && kind !== p.kind) {
      text += ` (the learner asks for ${article(p.kind)} ${p.kind})`;
    }
    return `${text}.`;
  }

  async function onPreview() {
    if (!page.pending || page.busy) return;
    const id = page.pending.request_id;
    const policy = readPolicy();
    setBusy(true);
    showError("");
    try {
      const r = await api("/api/preview", { request_id: id, policy });
      if (page.requestId !== id) return;
      page.preview = { policy, kind: r.kind, value: r.value, trace: r.trace };
      const outcome = $("outcome");
      outcome.className = "outcome";
      outcome.textContent = `Preview: ${outcomeWords(r.kind, r.value)}`;
      startAnimation();
    } catch (err) {
      showError(err.message);
    } finally {
      setBusy(false);
    }
  }

  async function onAnswer(skip) {
    if (!page.pending || page.busy) return;
    const id = page.pending.request_id;
    const body = { request_id: id, policy: skip ? null : readPolicy() };
    setBusy(true);
    showError("");
    try {
      const r = await api("/api/answer", body);
      const outcome = $("outcome");
      outcome.className = "outcome sent";
      outcome.textContent =
        r.answer === "demonstration"
          ? `Sent: ${article(r.kind)} ${r.kind} that stops ${whereWords(r.kind, r.outcome)}. Thank you!`
          : "Skipped: the learner explores towards its goal on its own.";
      page.pending = null;
      page.preview = null;
      page.anim = null;
      renderText();
      draw();
    } catch (err) {
      showError(err.message);
    } finally {
      setBusy(false);
    }
  }

  function randomPolicy() {
    setPolicy(sliders().map(() => (Math.round((Math.random() * 2 - 1) * 100) / 100).toFixed(2)));
  }

  // ----- drawing -----------------------------------------------------------------------------------------
  function startAnimation() {
    const trace = page.preview && page.preview.trace;
    if (!trace) {
      draw();
      return;
    }
    const anim = { start: performance.now(), end: traceEnd(trace) };
    page.anim = anim;
    $("table").dataset.animating = "1";
    const frame = (now) => {
      if (page.anim !== anim) return;
      const t = (now - anim.start) / 1000;
      if (t >= anim.end) {
        page.anim = null;
        draw();
      } else {
        draw(t);
        requestAnimationFrame(frame);
      }
    };
    requestAnimationFrame(frame);
  }

  function strokePath(ctx, view, pts, close) {
    ctx.beginPath();
    pts.forEach((p, i) => {
      const [x, y] = canvasPoint(view, p);
      if (i === 0) ctx.moveTo(x, y);
      else ctx.lineTo(x, y);
    });
    if (close) ctx.closePath();
  }

  function arcPoints(radius, a0, a1, n) {
    const pts = [];
    for (let i = 0; i <= n; i++) pts.push(tablePoint(lerp(a0, a1, i / n), radius));
    return pts;
  }

  function drawArm(ctx, view, posture, style) {
    ctx.save();
    ctx.strokeStyle = style.colour;
    ctx.lineWidth = style.width;
    ctx.lineCap = "round";
    ctx.lineJoin = "round";
    if (style.dash) ctx.setLineDash(style.dash);
    strokePath(ctx, view, posture, false);
    ctx.stroke();
    ctx.setLineDash([]);
    if (style.joints) {
      ctx.fillStyle = style.colour;
      for (const p of posture.slice(1)) {
        const [x, y] = canvasPoint(view, p);
        ctx.beginPath();
        ctx.arc(x, y, style.width * 0.75, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.restore();
  }

  function drawLabel(ctx, text, x, y, colour, align) {
    ctx.save();
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = align || "left";
    ctx.textBaseline = "middle";
    ctx.lineWidth = 3;
    ctx.strokeStyle = "rgba(255,255,255,0.9)";
    ctx.strokeText(text, x, y);
    ctx.fillStyle = colour;
    ctx.fillText(text, x, y);
    ctx.restore();
  }

  function draw(t) {
    const canvas = $("table");
    const ctx = canvas.getContext("2d");
    const size = canvas.clientWidth || 600;
    const dpr = window.devicePixelRatio || 1;
    const px = Math.round(size * dpr);
    if (canvas.width !== px || canvas.height !== px) {
      canvas.width = px;
      canvas.height = px;
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, size, size);
    const world = page.world;
    if (!world) return;
    if (!world.arm) {
      drawLabel(ctx, "This world has no drawing: the outcomes are given in words.", size / 2, size / 2, "#555", "center");
      return;
    }
    const radius = viewRadius();
    const view = { cx: size / 2, cy: size / 2, scale: (size / 2 - 26) / radius };
    page.view = view;
    const p = page.pending;

    // distance rings and the straight-ahead line
    const step = niceStep(radius);
    ctx.save();
    ctx.strokeStyle = "#eceef1";
    ctx.lineWidth = 1;
    for (let r = step; r <= radius * 1.5; r += step) {
      strokePath(ctx, view, arcPoints(r, -Math.PI, Math.PI, 120), true);
      ctx.stroke();
    }
    strokePath(ctx, view, [tablePoint(0, 0), tablePoint(0, radius * 1.5)], false);
    ctx.stroke();
    ctx.restore();

    // the outcome spaces: where a throw or a place may stop
    for (const space of world.spaces.filter(isPolar)) {
      const colour = KIND_COLOURS[space.name] || "#777";
      const [a0, d0] = space.low;
      const [a1, d1raw] = space.high;
      const d1 = Math.min(d1raw, radius * 1.5);
      const outer = arcPoints(d1, a0, a1, 120);
      const inner = arcPoints(d0, a1, a0, 120);
      const asked = p && p.request === "emulation" && p.kind === space.name;
      ctx.save();
      ctx.globalAlpha = asked ? 0.16 : 0.05;
      ctx.fillStyle = colour;
      strokePath(ctx, view, outer.concat(inner), true);
      ctx.fill();
      ctx.globalAlpha = asked ? 0.9 : 0.45;
      ctx.strokeStyle = colour;
      ctx.setLineDash([5, 4]);
      ctx.lineWidth = asked ? 2 : 1;
      ctx.stroke();
      ctx.restore();
      if (d1raw <= radius * 1.02 && d1raw * view.scale > 120) {
        const [x, y] = canvasPoint(view, tablePoint(a1 - 0.1, d1raw));
        drawLabel(ctx, `${space.name}s up to ${d1raw} m`, x, y, colour, "center");
      }
    }

    // the arm's reach
    ctx.save();
    ctx.strokeStyle = "#9aa1ab";
    ctx.lineWidth = 1.5;
    strokePath(ctx, view, arcPoints(reach(), -Math.PI, Math.PI, 120), true);
    ctx.stroke();
    ctx.restore();
    const [rx, ry] = canvasPoint(view, tablePoint(Math.PI, reach()));
    drawLabel(ctx, `reach ${reach().toFixed(2)} m`, rx, ry + 10, "#6d7480", "center");

    // the learner's outcomes so far
    ctx.save();
    ctx.globalAlpha = 0.55;
    for (const [kind, x, y] of page.dots) {
      ctx.fillStyle = KIND_COLOURS[kind] || "#777";
      const [cx, cy] = canvasPoint(view, [x, y]);
      ctx.fillRect(cx - 1.5, cy - 1.5, 3, 3);
    }
    ctx.restore();

    // the arm at rest, and the end posture of the sliders
    const links = world.arm.link_lengths;
    const rest = postureFromAngles(links.map(() => 0));
    drawArm(ctx, view, rest, { colour: "#c9cdd3", width: 6 });
    const policy = readPolicy();
    const preview = page.preview;
    const fresh = preview && samePolicy(preview.policy, policy);
    const ghost = endPosture(policy);
    const [hx, hy] = canvasPoint(view, handOf(ghost));
    canvas.dataset.hand = `${hx.toFixed(1)},${hy.toFixed(1)}`;
    if (!fresh) drawArm(ctx, view, ghost, { colour: GHOST_COLOUR, width: 2, dash: [6, 4], joints: true });
    if (page.drag && page.drag.target) {
      const [px, py] = canvasPoint(view, page.drag.target);
      ctx.save();
      ctx.strokeStyle = GHOST_COLOUR;
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.arc(px, py, 6, 0, 2 * Math.PI);
      ctx.stroke();
      if (page.drag.miss > OUT_OF_REACH) {
        ctx.setLineDash([2, 3]);
        ctx.beginPath();
        ctx.moveTo(hx, hy);
        ctx.lineTo(px, py);
        ctx.stroke();
      }
      ctx.restore();
      const words = page.drag.miss > OUT_OF_REACH ? "out of reach" : "a place";
      const left = px > size / 2;
      drawLabel(ctx, words, left ? px - 10 : px + 10, py + 14, GHOST_COLOUR, left ? "right" : "left");
    }

    // the goal
    const goal = goalPoint();
    if (goal) {
      const [gx, gy] = canvasPoint(view, goal);
      ctx.save();
      ctx.strokeStyle = GOAL_COLOUR;
      ctx.lineWidth = 2.5;
      ctx.beginPath();
      ctx.arc(gx, gy, 10, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.moveTo(gx - 15, gy);
      ctx.lineTo(gx + 15, gy);
      ctx.moveTo(gx, gy - 15);
      ctx.lineTo(gx, gy + 15);
      ctx.stroke();
      ctx.restore();
      drawLabel(ctx, `goal (${p.kind})`, gx + 16, gy - 12, GOAL_COLOUR);
      canvas.dataset.goal = `${gx.toFixed(1)},${gy.toFixed(1)}`;
    } else {
      delete canvas.dataset.goal;
    }

    // the preview: the arm moving, the ball in the hand, then sliding to rest
    if (preview && preview.trace) {
      const trace = preview.trace;
      const time = t === undefined ? traceEnd(trace) : t;
      const colour = KIND_COLOURS[preview.kind] || ARM_COLOUR;
      const path = trace.ball.filter((_, i) => trace.ball_times[i] <= time);
      const ball = sampleAt(trace.ball_times, trace.ball, time, mixPoint);
      ctx.save();
      ctx.globalAlpha = fresh ? 1 : 0.35;
      if (path.length > 1) {
        ctx.strokeStyle = colour;
        ctx.lineWidth = 1.5;
        ctx.setLineDash([3, 3]);
        strokePath(ctx, view, path.concat([ball]), false);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      if (fresh) {
        const posture = sampleAt(trace.times, trace.joints, time, mixPosture);
        drawArm(ctx, view, posture, { colour: ARM_COLOUR, width: 5, joints: true });
      }
      const [bx, by] = canvasPoint(view, ball);
      ctx.fillStyle = colour;
      ctx.strokeStyle = "#fff";
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.arc(bx, by, Math.max(world.arm.ball_radius * view.scale, 5), 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
      ctx.restore();
      if (t === undefined) {
        const last = trace.ball[trace.ball.length - 1];
        const [lx, ly] = canvasPoint(view, last);
        drawLabel(ctx, fresh ? `stopped (${preview.kind})` : "previous preview", lx + 10, ly + 14, colour);
        canvas.dataset.landed = `${lx.toFixed(1)},${ly.toFixed(1)}`;
      }
    } else {
      delete canvas.dataset.landed;
    }
    canvas.dataset.animating = t === undefined ? "0" : "1";

    // the shoulder and the scale
    const [sx, sy] = canvasPoint(view, [0, 0]);
    ctx.fillStyle = ARM_COLOUR;
    ctx.beginPath();
    ctx.arc(sx, sy, 5, 0, 2 * Math.PI);
    ctx.fill();
    const bar = step * view.scale;
    ctx.save();
    ctx.strokeStyle = "#5b616b";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(14, size - 14);
    ctx.lineTo(14 + bar, size - 14);
    ctx.moveTo(14, size - 18);
    ctx.lineTo(14, size - 10);
    ctx.moveTo(14 + bar, size - 18);
    ctx.lineTo(14 + bar, size - 10);
    ctx.stroke();
    ctx.restore();
    drawLabel(ctx, `${step} m`, 14 + bar / 2, size - 26, "#5b616b", "center");
    drawLabel(ctx, "straight ahead", sx, 12, "#8b919a", "center");
  }

  // ----- start -------------------------------------------------------------------------------------------
  function guarded(fn) {
    return (...args) => {
      try {
        const out = fn(...args);
        if (out && typeof out.catch === "function") out.catch((err) => showError(err.message || err));
      } catch (err) {
        showError(err.message || err);
      }
    };
  }

  async function start() {
    try {
      page.world = await api("/api/world");
    } catch (err) {
      showError(err.message);
      setTimeout(start, RETRY_MS);
      return;
    }
    buildControls();
    $("table").classList.toggle("draggable", canDrag());
    renderText();
    draw();
    poll();
  }

  $("preview").addEventListener("click", guarded(onPreview));
  $("submit").addEventListener("click", guarded(() => onAnswer(false)));
  $("skip").addEventListener("click", guarded(() => onAnswer(true)));
  $("random").addEventListener("click", guarded(randomPolicy));
  $("reset").addEventListener("click", guarded(() => setPolicy(sliders().map(() => "0"))));
  $("whole-table").addEventListener("change", guarded(() => draw()));
  $("table").addEventListener("pointerdown", guarded(onPointerDown));
  $("table").addEventListener("pointermove", guarded(onPointerMove));
  for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) {
    $("table").addEventListener(type, guarded(onPointerUp));
  }
  window.addEventListener("resize", guarded(() => (page.anim ? null : draw())));
  window.addEventListener("error", (event) => showError(`page error: ${event.message}`));
  start();
})();
