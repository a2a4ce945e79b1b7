// Shapes of the view in map metres (drawn under the view's map-to-canvas transform, so a
// width in pixels is divided by the transform's scale): field arrows, polylines, goal and
// click markers.

/** The field's arrows [[x, y, ux, uy], ...] as one Path2D in map metres. */
export function arrowsPath(arrows) {
  const len = 0.7 * spacing(arrows);
  const head = 0.35 * len;
  const p = new Path2D();
  for (const [x, y, ux, uy] of arrows) {
    const n = Math.hypot(ux, uy);
    if (!(n > 0)) continue;
    const dx = ux / n;
    const dy = uy / n;
    const tx = x + dx * len * 0.5;
    const ty = y + dy * len * 0.5;
    p.moveTo(x - dx * len * 0.5, y - dy * len * 0.5);
    p.lineTo(tx, ty);
    // Two barbs at +-150 degrees from the arrow's direction.
    p.moveTo(tx + head * (-0.866 * dx + 0.5 * dy), ty + head * (-0.866 * dy - 0.5 * dx));
    p.lineTo(tx, ty);
    p.lineTo(tx + head * (-0.866 * dx - 0.5 * dy), ty + head * (-0.866 * dy + 0.5 * dx));
  }
  return p;
}

/** A goal: a cross in a ring, in the robot's colour (bigger for the selected one). */
export function paintGoal(ctx, [gx, gy], colour, scale, sel) {
  const s = (sel ? 9 : 7) / scale;
  ctx.beginPath();
  ctx.arc(gx, gy, s, 0, 2 * Math.PI);
  ctx.moveTo(gx - 1.6 * s, gy);
  ctx.lineTo(gx + 1.6 * s, gy);
  ctx.moveTo(gx, gy - 1.6 * s);
  ctx.lineTo(gx, gy + 1.6 * s);
  ctx.strokeStyle = 'rgba(10, 14, 18, 0.8)';
  ctx.lineWidth = 4.5 / scale;
  ctx.stroke();
  ctx.strokeStyle = colour;
  ctx.lineWidth = 2.5 / scale;
  ctx.stroke();
}

/** The last click: a white ring while it is on its way, a red cross once refused. */
export function paintMark(ctx, {x, y, refused}, scale) {
  const s = 8 / scale;
  ctx.beginPath();
  if (refused) {
    ctx.moveTo(x - s, y - s);
    ctx.lineTo(x + s, y + s);
    ctx.moveTo(x - s, y + s);
    ctx.lineTo(x + s, y - s);
  } else {
    ctx.arc(x, y, s, 0, 2 * Math.PI);
  }
  ctx.strokeStyle = 'rgba(10, 14, 18, 0.8)';
  ctx.lineWidth = 5 / scale;
  ctx.stroke();
  ctx.strokeStyle = refused ? '#ff5d5d' : '#ffffff';
  ctx.lineWidth = 2.5 / scale;
  ctx.stroke();
}

/** A Path2D through [[x, y], ...] (map metres), or null with fewer than two points. */
export function polyline(points) {
  if (!Array.isArray(points) || points.length < 2) return null;
  const p = new Path2D();
  p.moveTo(points[0][0], points[0][1]);
  for (let i = 1; i < points.length; i += 1) p.lineTo(points[i][0], points[i][1]);
  return p;
}

/** The arrows' grid spacing [m]: the smallest positive step between their x positions. */
function spacing(arrows) {
  const xs = [...new Set(arrows.map((a) => a[0]))].sort((a, b) => a - b);
  let best = Infinity;
  for (let i = 1; i < xs.length; i += 1) best = Math.min(best, xs[i] - xs[i - 1]);
  return Number.isFinite(best) && best > 1e-6 ? best : 0.1;
}

/** A `#rrggbb` colour with an alpha. */
export function withAlpha(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${alpha})`;
}
