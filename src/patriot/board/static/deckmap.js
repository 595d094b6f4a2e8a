// PATRIOT Ouija board drawing: the deck from the deck data file and each asset's symbol and tag.
// Loaded before board.js; plain functions on SVG elements, no state of their own.
//
// Frames: deck x forward (bow), y to port (SPEC 1). The SVG user unit is one metre with
// svg_x = deck_x and svg_y = -deck_y, so the bow is to the right and port is up. An asset's
// symbol is drawn in its model frame (+x nose, +y port, drawn with svg y = -model y, metres) inside
// a group that board.js places with transform="translate(x, -y) rotate(-yaw_deg)".
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";

function svgEl(tag, attrs = {}, parent = null) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  if (parent) parent.appendChild(el);
  return el;
}

function pointsAttr(polygon) {
  return polygon.map(([x, y]) => `${x},${-y}`).join(" ");
}

function centroid(polygon) {
  let x = 0, y = 0;
  for (const p of polygon) { x += p[0]; y += p[1]; }
  return [x / polygon.length, y / polygon.length];
}

// ---------------------------------------------------------------- deck drawing

// Outline, zones, landing area, elevators, catapults, island, compass and scale into <g> layer.
function drawDeck(deck, layer) {
  layer.replaceChildren();
  svgEl("polygon", { points: pointsAttr(deck.outline), class: "deck-surface" }, layer);
  const special = new Set(["landing area", ...deck.catapults.map((c) => c.name),
    ...deck.elevators.map((e) => e.name)]);
  const named = deck.zones.filter((zone) => !special.has(zone.name));
  for (const zone of named) {
    svgEl("polygon", { points: pointsAttr(zone.polygon), class: "zone", "data-zone": zone.name }, layer);
  }
  svgEl("polygon", { points: pointsAttr(deck.landing_area.polygon), id: "landing-area",
    class: "landing-area" }, layer);
  if (deck.markings && deck.markings.landing_centerline) {
    const [a, b] = deck.markings.landing_centerline;
    svgEl("line", { x1: a[0], y1: -a[1], x2: b[0], y2: -b[1], class: "landing-centerline" }, layer);
  }
  for (const el of deck.elevators) {
    svgEl("polygon", { points: pointsAttr(el.polygon), class: "elevator", "data-elevator": el.name }, layer);
    const [cx, cy] = centroid(el.polygon);
    svgEl("text", { x: cx, y: -cy, class: "fixture-name" }, layer).textContent =
      el.name.replace("elevator", "EL ");
  }
  for (const cat of deck.catapults) {
    const [a, b] = [cat.start, cat.end];
    svgEl("line", { x1: a[0], y1: -a[1], x2: b[0], y2: -b[1], class: "catapult", "data-catapult": cat.name },
      layer);
    svgEl("circle", { cx: b[0], cy: -b[1], r: 1.2, class: "catapult-end" }, layer);
    const angle = Math.atan2(-(b[1] - a[1]), b[0] - a[0]) * 180 / Math.PI;
    svgEl("text", { x: a[0] + 2, y: -a[1] - 1.2, class: "fixture-name cat-name",
      transform: `rotate(${angle} ${a[0]} ${-a[1]})` }, layer).textContent = cat.name.replace("cat", "CAT ");
  }
  for (const zone of named) {
    const [cx, cy] = centroid(zone.polygon);
    svgEl("text", { x: cx, y: -cy, class: "zone-name" }, layer).textContent = zone.name.toUpperCase();
  }
  const island = deck.island.footprint;
  svgEl("polygon", { points: pointsAttr(island), class: "island" }, layer);
  const [ix, iy] = centroid(island);
  svgEl("text", { x: ix, y: -iy, class: "island-name" }, layer).textContent = "ISLAND";
  svgEl("text", { x: deck.length - 2, y: -deck.width / 2 - 4, class: "compass" }, layer).textContent =
    "BOW ▶";
  svgEl("text", { x: 2, y: -deck.width / 2 - 4, class: "compass start" }, layer).textContent =
    "▲ PORT   ◀ FANTAIL";
  svgEl("text", { x: 2, y: 34, class: "compass start" }, layer).textContent = "▼ STARBOARD";
  const bar = svgEl("g", { class: "scale-bar", transform: "translate(250 32)" }, layer);
  svgEl("line", { x1: 0, y1: 0, x2: 50, y2: 0 }, bar);
  svgEl("line", { x1: 0, y1: -1, x2: 0, y2: 1 }, bar);
  svgEl("line", { x1: 50, y1: -1, x2: 50, y2: 1 }, bar);
  svgEl("text", { x: 25, y: -1.5 }, bar).textContent = "50 m";
}

// ---------------------------------------------------------------- asset symbols

// Planforms in model metres (port half, nose to tail) of a reference airframe, scaled per class to
// its length and span and mirrored to starboard. Folded wings clamp |y| to span_folded / 2.
const PLANFORMS = {
  fighter: { length: 17.1, span: 12.3, half: [[8.55, 0], [7.0, 0.45], [5.0, 0.75], [3.5, 1.0],
    [1.5, 1.6], [0.8, 2.0], [-1.0, 6.15], [-2.6, 6.15], [-3.2, 2.3], [-4.6, 2.0], [-5.6, 2.1],
    [-7.2, 3.3], [-8.0, 3.3], [-7.6, 1.2], [-8.55, 0.9], [-8.55, 0]] },
  turboprop: { length: 17.2, span: 24.6, half: [[8.6, 0], [7.8, 0.9], [3.2, 1.1], [2.2, 12.3],
    [0.4, 12.3], [0.0, 1.1], [-6.0, 0.7], [-6.6, 3.9], [-8.6, 3.9], [-8.4, 0]] },
};

function planformPath(planform, length, span, spanFolded, folded) {
  const kx = length / planform.length, ky = span / planform.span;
  const limit = folded ? spanFolded / 2 : Infinity;
  const port = planform.half.map(([x, y]) => [x * kx, Math.min(y * ky, limit)]);
  const starboard = port.slice().reverse().map(([x, y]) => [x, -y]);
  const pts = port.concat(starboard);
  return "M" + pts.map(([x, y]) => `${x.toFixed(2)},${(-y).toFixed(2)}`).join("L") + "Z";
}

const UNKNOWN_CLASS = { category: "equipment", shape: "equipment", length: 3, span: 2, span_folded: 2 };

function buildSymbol(group, asset, info) {
  group.replaceChildren();
  const folded = asset.wings === "folded";
  if (info.category === "aircraft" && info.shape === "helicopter") {
    // bounding box = front rotor tip to tail rotor; the main rotor hub sits span/2 behind the front
    const hub = info.length / 2 - info.span / 2, tail = -info.length / 2;
    if (!folded) svgEl("circle", { cx: hub, r: info.span / 2, class: "rotor" }, group);
    svgEl("rect", { x: tail + 0.8, y: -0.4, width: hub - tail - 2, height: 0.8, class: "body" }, group);
    svgEl("ellipse", { cx: hub - 0.3, rx: 4.3, ry: 1.7, class: "body" }, group);
    svgEl("rect", { x: tail + 0.3, y: -1.6, width: 0.6, height: 3.2, rx: 0.2, class: "body" }, group);
    if (folded) {
      for (const side of [-1, 1]) {
        svgEl("path", { d: `M${hub},${side * 0.5} L${tail + 2},${side * 0.9}`, class: "blade" }, group);
      }
    }
    svgEl("path", { d: `M${(hub + 3.6).toFixed(2)},0 L${(hub + 2).toFixed(2)},0`, class: "canopy" }, group);
  } else if (info.category === "aircraft") {
    const planform = PLANFORMS[info.shape] || PLANFORMS.fighter;
    svgEl("path", { d: planformPath(planform, info.length, info.span, info.span_folded, folded),
      class: "body" }, group);
    svgEl("path", { d: `M${(info.length * 0.36).toFixed(2)},0 L${(info.length * 0.16).toFixed(2)},0`,
      class: "canopy" }, group);
    if (info.shape === "turboprop") {  // the radar rotodome above the wing root
      svgEl("circle", { cx: -info.length * 0.09, r: info.length * 0.21, class: "rotodome" }, group);
    }
  } else if (info.category === "person") {
    svgEl("circle", { r: 1.1, class: "body" }, group);
    if (asset.yaw_deg !== null) svgEl("path", { d: "M1.1,0 L2.3,0", class: "heading" }, group);
  } else {
    const l = info.length, w = info.span;
    svgEl("rect", { x: -l / 2, y: -w / 2, width: l, height: w, rx: 0.4, class: "body" }, group);
    svgEl("path", { d: `M${l / 2 - 0.9},${-w / 2 + 0.3} L${l / 2 - 0.2},0 L${l / 2 - 0.9},${w / 2 - 0.3}`,
      class: "heading" }, group);
  }
  group.dataset.shapeKey = `${asset.class}/${asset.wings || ""}/${info.length}`;
}

function markerNuts(asset) {
  const m = asset.markers || {};
  const nuts = [];
  if (m.down) nuts.push(["D", "down", "down for maintenance"]);
  if (m.fuel === "low") nuts.push(["F", "fuel-low", "fuel low"]);
  if (m.fuel === "fueling") nuts.push(["F", "fuel-fueling", "fueling"]);
  if (m.fuel === "full") nuts.push(["F", "fuel-full", "fueled"]);
  if (m.ordnance === "loaded") nuts.push(["O", "ord-loaded", "ordnance loaded"]);
  if (m.ordnance === "armed") nuts.push(["O", "ord-armed", "ordnance armed"]);
  if (m.launch_wave) nuts.push([String(m.launch_wave), "wave", `launch wave ${m.launch_wave}`]);
  if (m.chained) nuts.push(["C", "chained", "chained"]);
  if (m.engine_turning) nuts.push(["E", "engine", "engine turning"]);
  return nuts;
}

function drawTag(tag, asset, info) {
  tag.replaceChildren();
  const big = info.category === "aircraft";
  const title = asset.side_number || (big ? asset.id : "");
  const below = big ? Math.max(info.span, info.length) / 2 * 0.62 + 2.2 : 2.8;
  if (title) {
    svgEl("text", { y: 1.1, class: big ? "side-number" : "small-id" }, tag).textContent = title;
  }
  const sub = big ? `${asset.class.toUpperCase()} ${Math.round(asset.confidence * 100)}%` : asset.id;
  svgEl("text", { y: below + 1.5, class: "sub-tag" }, tag).textContent =
    asset.stale ? `${sub} · ${asset.predicted ? "PRED" : "STALE"}` : sub;
  const nuts = markerNuts(asset);
  nuts.forEach(([text, kind, tip], i) => {
    const g = svgEl("g", { class: `nut ${kind}`, transform: `translate(${(i - (nuts.length - 1) / 2) * 3.1} ${below + 4.2})` }, tag);
    svgEl("title", {}, g).textContent = tip;
    svgEl("circle", { r: 1.35 }, g);
    svgEl("text", { y: 0.55 }, g).textContent = text;
  });
}

// ---------------------------------------------------------------- headings as deck crews read them

// The records keep SPEC yaw: degrees counter-clockwise from the bow seen from above, in
// (-180, 180]. Deck crews read a heading as 0–359° clockwise from the bow (090 = to starboard,
// 270 = to port). These convert for display and for the operator's entries only.
function deckHeading(yaw) {
  if (yaw === null || yaw === undefined) return null;
  return ((Math.round(-yaw) % 360) + 360) % 360;
}

function formatHeading(yaw) {
  const heading = deckHeading(yaw);
  return heading === null ? "—" : String(heading).padStart(3, "0");
}

function yawFromHeading(heading) {
  const yaw = ((-Number(heading) % 360) + 360) % 360;  // [0, 360)
  return yaw > 180 ? yaw - 360 : yaw;                  // (-180, 180]
}

// ---------------------------------------------------------------- labels clear of the map's names

// Zone, fixture and island names that an asset or its tag covers are hidden (class
// "name-covered"), so the live labels stay readable; they show again when the deck clears.
function declutterNames() {
  const covers = [...document.querySelectorAll("#tag-layer text, #asset-layer .body")]
    .map((el) => el.getBoundingClientRect()).filter((r) => r.width > 0 && r.height > 0);
  for (const name of document.querySelectorAll("#deck-layer .zone-name, #deck-layer .fixture-name, #deck-layer .island-name")) {
    name.classList.remove("name-covered");
    const box = name.getBoundingClientRect();
    const hit = covers.some((r) => r.left < box.right && box.left < r.right && r.top < box.bottom && box.top < r.bottom);
    name.classList.toggle("name-covered", hit);
  }
}
