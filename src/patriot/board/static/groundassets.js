// People and vehicles on the map (loaded after deckmap.js, before board.js): a person's dot takes
// its role's jersey colour when the feed names one (role-<colour>, see board.css), and a
// vehicle's heading mark shows only when its heading is measured (no-heading otherwise).
// Track state is drawn as for the aircraft: a coasting (predicted) asset is faded and dashed.
"use strict";

const JERSEY_ROLES = ["yellow", "blue", "green", "red", "purple", "brown", "white"];

// Called by renderAssets for each asset's group after its classes are set.
function styleGroundAsset(group, asset, info) {
  if (info.category === "person" && JERSEY_ROLES.includes(asset.role)) {
    group.classList.add(`role-${asset.role}`);
  }
  if (info.category !== "aircraft" && asset.yaw_deg === null) group.classList.add("no-heading");
}
