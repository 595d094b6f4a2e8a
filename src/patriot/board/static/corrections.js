// PATRIOT Ouija board: the operators' corrections. Drag an asset to move it; the selected card's
// MOVE (x, y, heading), REMOVE and MERGE; the corrections card's PLACE (right-click the map to pick
// the point) and UNDO; the run's corrections listed with who made them. Each posts to
// /api/corrections/<action> with the operator's name and the run the page shows. Headings are
// entered and shown 0–359° clockwise from the bow and sent as SPEC yaw (deckmap.js converts).
// Loaded after board.js, whose state (board) and helpers (authorised, opStatus, select) it uses.
"use strict";

const NAME_KEY = "patriot-operator-name";
const DRAG_START_PX = 4;  // a press that moves less is a click (select), not a drag

board.drag = null;         // {id, pointerId, startX, startY, x, y, yaw, moved}
board.justDragged = false;
board.correctionsSeq = -1; // the newest correction the log on the page shows

function operatorName() {
  return $("operator-name").value.trim();
}

async function postCorrection(action, body) {
  const name = operatorName();
  const full = { ...body, run: board.live ? board.live.run : undefined };
  if (name) full.operator = name;
  const reply = await authorised(`/api/corrections/${action}`, full);
  if (!reply) return null;
  const done = await reply.json();
  opStatus(`#${done.seq} ${action} ${done.id || ""}`.trim());
  return done;
}

function deckPoint(event) {
  const svg = $("deck");
  const p = svg.createSVGPoint();
  p.x = event.clientX; p.y = event.clientY;
  const q = p.matrixTransform(svg.getScreenCTM().inverse());
  return { x: q.x, y: -q.y };
}

// ---------------------------------------------------------------- drag to move

// Called by the asset group's pointerdown (board.js): while signed in and live, a press that
// moves is a drag of the asset; the release posts its new position (heading kept).
function startAssetDrag(event, asset) {
  if (!board.operator || board.history || event.button !== 0) return false;
  board.drag = { id: asset.id, pointerId: event.pointerId, startX: event.clientX, startY: event.clientY,
    x: asset.x, y: asset.y, yaw: asset.yaw_deg, moved: false, grab: deckPoint(event), from: [asset.x, asset.y] };
  $("deck").setPointerCapture(event.pointerId);
  return true;
}

function dragTransform(drag) {
  const yaw = drag.yaw === null ? 0 : drag.yaw;
  return `translate(${drag.x.toFixed(3)} ${(-drag.y).toFixed(3)}) rotate(${(-yaw).toFixed(3)})`;
}

function onDragMove(event) {
  const drag = board.drag;
  if (!drag || event.pointerId !== drag.pointerId) return;
  if (!drag.moved && Math.hypot(event.clientX - drag.startX, event.clientY - drag.startY) < DRAG_START_PX) return;
  drag.moved = true;
  const here = deckPoint(event);
  drag.x = drag.from[0] + here.x - drag.grab.x;
  drag.y = drag.from[1] + here.y - drag.grab.y;
  const group = document.querySelector(`#asset-layer g.asset[data-id="${CSS.escape(drag.id)}"]`);
  const tag = document.querySelector(`#tag-layer g.tag[data-id="${CSS.escape(drag.id)}"]`);
  if (group) { group.setAttribute("transform", dragTransform(drag)); group.classList.add("dragging"); }
  if (tag) tag.setAttribute("transform", `translate(${drag.x.toFixed(3)} ${(-drag.y).toFixed(3)})`);
}

async function onDragEnd(event) {
  const drag = board.drag;
  if (!drag || event.pointerId !== drag.pointerId) return;
  board.drag = null;
  if (!drag.moved) { select(drag.id); return; }
  board.justDragged = true;
  setTimeout(() => { board.justDragged = false; }, 0);
  const body = { id: drag.id, x: Math.round(drag.x * 10) / 10, y: Math.round(drag.y * 10) / 10 };
  await postCorrection("move", body);
  if (board.shown) render(board.shown);
}

// ---------------------------------------------------------------- the forms

function selectedAsset() {
  return board.shown ? board.shown.assets.find((a) => a.id === board.selected) : undefined;
}

async function moveSelected(event) {
  event.preventDefault();
  const a = selectedAsset();
  if (!a) return;
  const hdg = $("move-hdg").value;
  const body = { id: a.id, x: Number($("move-x").value), y: Number($("move-y").value) };
  if (hdg !== "" && a.yaw_deg !== null) body.yaw_deg = yawFromHeading(hdg);
  if (await postCorrection("move", body)) $("move-form").dataset.dirty = "0";
}

async function removeSelected() {
  if (board.selected) await postCorrection("remove", { id: board.selected });
}

async function mergeSelected() {
  const other = $("merge-with").value;
  if (board.selected && other) await postCorrection("merge", { ids: [board.selected, other] });
}

async function placeAsset(event) {
  event.preventDefault();
  const cls = $("place-class").value;
  const body = { class: cls, x: Number($("place-x").value), y: Number($("place-y").value),
    side_number: $("place-side").value.trim() };
  if (cls !== "person") body.yaw_deg = yawFromHeading($("place-hdg").value || 0);
  const done = await postCorrection("place", body);
  if (done) select(done.id);
}

async function undo(seq = null) {
  await postCorrection("undo", seq === null ? {} : { seq });
}

// Right-click on the map: the place form takes the point.
function pickPlacePoint(event) {
  event.preventDefault();
  const p = deckPoint(event);
  $("place-x").value = p.x.toFixed(1);
  $("place-y").value = p.y.toFixed(1);
  $("place-x").focus();
}

// ---------------------------------------------------------------- on each picture

function renderCorrections(picture) {
  const a = picture.assets.find((x) => x.id === board.selected);
  const editable = board.operator && !board.history;
  document.body.classList.toggle("operator-mode", editable);
  for (const el of document.querySelectorAll("#move-form input, #move-form button, #move-form select")) {
    el.disabled = !editable || !a;
  }
  for (const el of document.querySelectorAll("#place-form input, #place-form select, #place-form button, #undo")) {
    el.disabled = !editable;
  }
  const form = $("move-form");
  if (a && !form.contains(document.activeElement) && form.dataset.dirty !== "1") {
    $("move-x").value = a.x.toFixed(1);
    $("move-y").value = a.y.toFixed(1);
    $("move-hdg").value = deckHeading(a.yaw_deg) === null ? "" : deckHeading(a.yaw_deg);
  }
  const merge = $("merge-with");
  const others = picture.assets.filter((x) => x.id !== board.selected && a &&
    classInfo(x.class).category === classInfo(a.class).category).map((x) => x.id);
  if (merge.dataset.options !== others.join(",")) {
    merge.replaceChildren(...others.map((id) => Object.assign(document.createElement("option"), { value: id, textContent: id })));
    merge.dataset.options = others.join(",");
  }
  if (!board.history && picture.corrections_seq !== board.correctionsSeq) {
    board.correctionsSeq = picture.corrections_seq;
    loadCorrectionLog(picture.run);
  }
}

async function loadCorrectionLog(run) {
  const list = $("correction-log");
  if (!run) { list.replaceChildren(); return; }
  const reply = await fetch(`/api/runs/${encodeURIComponent(run)}/corrections`);
  if (!reply.ok) return;
  const log = await reply.json();
  const items = log.corrections.slice(-8).reverse().map((c) => {
    const li = document.createElement("li");
    li.dataset.seq = c.seq;
    li.className = c.undone_by ? "undone" : "";
    const span = document.createElement("span");
    const when = new Date(c.wall * 1000).toLocaleTimeString("en-GB", { hour12: false });
    const what = c.action === "undo" ? `undo #${c.undoes}` : c.action === "merge" ? `merge ${c.merged_id} → ${c.id}` : `${c.action} ${c.id}`;
    span.textContent = `#${c.seq} ${what} · ${c.who} · ${when}`;
    li.appendChild(span);
    if (c.action !== "undo" && !c.undone_by && board.operator) {
      const button = Object.assign(document.createElement("button"), { type: "button", textContent: "UNDO" });
      button.addEventListener("click", () => undo(c.seq));
      li.appendChild(button);
    }
    return li;
  });
  list.replaceChildren(...items);
}

function setUpCorrections() {
  const name = $("operator-name");
  name.value = localStorage.getItem(NAME_KEY) || "";
  name.addEventListener("change", () => localStorage.setItem(NAME_KEY, operatorName()));
  const svg = $("deck");
  svg.addEventListener("pointermove", onDragMove);
  svg.addEventListener("pointerup", onDragEnd);
  svg.addEventListener("pointercancel", () => { board.drag = null; if (board.shown) render(board.shown); });
  svg.addEventListener("contextmenu", pickPlacePoint);
  $("move-form").addEventListener("submit", moveSelected);
  $("move-form").addEventListener("input", () => { $("move-form").dataset.dirty = "1"; });
  $("remove").addEventListener("click", removeSelected);
  $("merge").addEventListener("click", mergeSelected);
  $("place-form").addEventListener("submit", placeAsset);
  $("undo").addEventListener("click", () => undo());
}
