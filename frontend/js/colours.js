// Colours shared by the 3D view, the tables and the charts: one per vehicle of the team.

const ROBOT_COLOURS = ["#d1495b", "#2e86ab", "#3c9d4e", "#e08e0b", "#8e44ad", "#16a085", "#7f8c8d", "#c0392b"];

/** The colour of vehicle `i` (0-based) as a CSS hex string. */
export function robotColour(i) {
  return ROBOT_COLOURS[i % ROBOT_COLOURS.length];
}
