// The workspace view on canvas#view: the camera frame with the edge map, the guidance field,
// the ideal paths, the driven trajectories, every robot and its goal drawn over it.
//
// The view covers exactly the grid of the `map` message: view fraction (u right, v down)
// maps to the map frame (x right, y up, origin at the grid's bottom-left corner) as
// x = x0 + u * W * r, y = y0 + (1 - v) * H * r. Static layers (the edge picture, the field
// arrows, each robot's paths) are prepared once per message, so a repaint is a handful of
// drawImage and stroke calls: cheap enough for the camera's rate on a busy machine.

import {arrowsPath, paintGoal, paintMark, polyline, withAlpha} from './shapes.js';

// The sim's id disc colours (MARKER_PALETTE_BGR as RGB): the overlay matches the camera.
export const ROBOT_COLOURS = ['#e61e1e', '#28c828', '#145ae6', '#e6dc14', '#d228d2'];
const EDGE_COLOUR = '#00e5ff';
const FIELD_COLOUR = 'rgba(255, 255, 255, 0.55)';
const EMPTY_COLOUR = '#1b2128';

export const LAYERS = ['camera', 'edges', 'field', 'path', 'trajectory', 'robots'];

export class View {
  constructor(canvas, counters) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d', {alpha: false});
    this.counters = counters;          // window.ispace: framesPainted, firstPaintMs
    this.layers = Object.fromEntries(LAYERS.map((name) => [name, true]));
    this.selected = null;
    this.colours = new Map();           // robot id -> colour
    this.maps = new Map();              // robot id -> map message
    this.edges = new Map();             // robot id -> tinted canvas of the grid's size
    this.fields = new Map();            // robot id -> Path2D in map units
    this.paths = new Map();             // robot id -> {path, trajectory} Path2D
    this.robots = {};                   // the latest state's robots
    this.frame = null;                  // ImageBitmap being shown
    this.frameSize = null;              // [w, h] of the last frame
    this.frameRobots = new Set();       // robots that ever sent a frame
    this.freshFrame = false;            // a frame not yet painted
    this.scheduled = false;
    this.decoding = false;
    this.nextBlob = null;
    this.paintTimes = [];               // performance.now() of the last painted frames
    this.mark = null;                   // the last click: {x, y, refused, until}
  }

  // --- geometry -------------------------------------------------------------------------

  /** The map message the view shows: the selected robot's, else any. */
  geometry() {
    return this.maps.get(this.selected) ?? this.maps.values().next().value ?? null;
  }

  /** Width / height of the view (grid, else frame, else 4:3). */
  aspect() {
    const g = this.geometry();
    if (g) return g.width / g.height;
    if (this.frameSize) return this.frameSize[0] / this.frameSize[1];
    return 4 / 3;
  }

  /** Size the canvas to the largest rectangle of the view's aspect inside `box`. */
  fit(box) {
    const a = this.aspect();
    let w = box.width;
    let h = w / a;
    if (h > box.height) {
      h = box.height;
      w = h * a;
    }
    w = Math.max(160, Math.floor(w));
    h = Math.max(120, Math.floor(w / a));
    this.canvas.style.width = `${w}px`;
    this.canvas.style.height = `${h}px`;
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const bw = Math.round(w * dpr);
    const bh = Math.round(h * dpr);
    if (this.canvas.width !== bw || this.canvas.height !== bh) {
      this.canvas.width = bw;
      this.canvas.height = bh;
      this.request();
    }
  }

  /** View fractions (u right, v down) of a point given in client (CSS) pixels. */
  fractions(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    return {u: (clientX - r.left) / r.width, v: (clientY - r.top) / r.height};
  }

  /** Map-frame point [m] of view fractions, or null before a map. */
  toMap(u, v) {
    const g = this.geometry();
    if (!g) return null;
    return {
      x: g.origin[0] + u * g.width * g.resolution,
      y: g.origin[1] + (1 - v) * g.height * g.resolution,
    };
  }

  /** The canvas transform [a, b, c, d, e, f] from map metres to canvas pixels. */
  transform() {
    const g = this.geometry();
    const cw = this.canvas.width;
    const ch = this.canvas.height;
    if (!g) return null;
    const sx = cw / (g.width * g.resolution);
    const sy = ch / (g.height * g.resolution);
    return [sx, 0, 0, -sy, -g.origin[0] * sx, ch + g.origin[1] * sy];
  }

  // --- data -----------------------------------------------------------------------------

  setRobots(ids) {
    this.colours = new Map(ids.map((id, i) => [id, ROBOT_COLOURS[i % ROBOT_COLOURS.length]]));
  }

  colour(id) {
    return this.colours.get(id) ?? '#cccccc';
  }

  select(id) {
    this.selected = id;
    this.request();
  }

  setMap(msg) {
    this.maps.set(msg.robot, msg);
    this.request();
  }

  /** A camera frame (JPEG blob): decoded off the main thread, the newest one wins. */
  frameBlob(robot, blob) {
    this.frameRobots.add(robot);
    const shown = this.selected === null || robot === this.selected ||
      !this.frameRobots.has(this.selected);
    if (!shown) return;
    if (this.decoding) {
      if (this.nextBlob) this.counters.framesDropped += 1;
      this.nextBlob = blob;
      return;
    }
    this.decode(blob);
  }

  decode(blob) {
    this.decoding = true;
    createImageBitmap(blob).then((bitmap) => {
      if (this.frame) this.frame.close();
      this.frame = bitmap;
      this.frameSize = [bitmap.width, bitmap.height];
      this.freshFrame = true;
      this.request();
    }).catch(() => {
      this.counters.framesBad += 1;
    }).finally(() => {
      this.decoding = false;
      const next = this.nextBlob;
      this.nextBlob = null;
      if (next) this.decode(next);
    });
  }

  /** The edge picture (RGBA PNG, edge cells opaque), tinted once into its own canvas. */
  edgesBlob(robot, blob) {
    createImageBitmap(blob).then((bitmap) => {
      const c = document.createElement('canvas');
      c.width = bitmap.width;
      c.height = bitmap.height;
      const g = c.getContext('2d');
      g.drawImage(bitmap, 0, 0);
      g.globalCompositeOperation = 'source-in';
      g.fillStyle = EDGE_COLOUR;
      g.fillRect(0, 0, c.width, c.height);
      bitmap.close();
      this.edges.set(robot, c);
      this.request();
    }).catch(() => {});
  }

  setField(msg) {
    this.fields.set(msg.robot, arrowsPath(msg.arrows ?? []));
    this.request();
  }

  setState(robots) {
    this.robots = robots ?? {};
    for (const [id, r] of Object.entries(this.robots)) {
      this.paths.set(id, {path: polyline(r.path), trajectory: polyline(r.trajectory)});
    }
    this.request();
  }

  /** Mark a clicked map point (a ring; a cross once refused) for `ms` milliseconds. */
  setMark(point, refused, ms) {
    if (!point) return;
    this.mark = {x: point.x, y: point.y, refused, until: performance.now() + ms};
    setTimeout(() => this.request(), ms + 20);
    this.request();
  }

  clearMark() {
    this.mark = null;
    this.request();
  }

  setLayer(name, on) {
    this.layers[name] = on;
    this.request();
  }

  // --- painting -------------------------------------------------------------------------

  request() {
    if (this.scheduled) return;
    this.scheduled = true;
    requestAnimationFrame(() => {
      this.scheduled = false;
      this.paint();
    });
  }

  paint() {
    const started = performance.now();
    const ctx = this.ctx;
    const cw = this.canvas.width;
    const ch = this.canvas.height;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    const drawFrame = this.layers.camera && this.frame !== null;
    if (drawFrame) {
      ctx.imageSmoothingEnabled = true;
      ctx.drawImage(this.frame, 0, 0, cw, ch);
    } else {
      ctx.fillStyle = EMPTY_COLOUR;
      ctx.fillRect(0, 0, cw, ch);
    }
    const t = this.transform();
    if (t) {
      const scale = t[0];
      const edges = this.edges.get(this.selected);
      if (this.layers.edges && edges) {
        ctx.imageSmoothingEnabled = false;
        ctx.globalAlpha = 0.85;
        ctx.drawImage(edges, 0, 0, cw, ch);
        ctx.globalAlpha = 1;
      }
      ctx.setTransform(...t);
      ctx.lineCap = 'round';
      ctx.lineJoin = 'round';
      const field = this.fields.get(this.selected);
      if (this.layers.field && field) {
        ctx.strokeStyle = FIELD_COLOUR;
        ctx.lineWidth = 1.1 / scale;
        ctx.stroke(field);
      }
      this.paintPaths(ctx, scale);
      if (this.layers.robots) this.paintRobots(ctx, scale, t);
      if (this.mark && performance.now() < this.mark.until) paintMark(ctx, this.mark, scale);
      ctx.setTransform(1, 0, 0, 1, 0, 0);
    }
    const now = performance.now();
    // the mean time of a paint [ms] (exponential, over about 20 paints)
    this.counters.paintMs += 0.05 * (now - started - this.counters.paintMs);
    if (drawFrame && this.freshFrame) {
      this.freshFrame = false;
      this.counters.framesPainted += 1;
      if (this.counters.firstPaintMs === null) this.counters.firstPaintMs = now;
      this.paintTimes.push(now);
      while (this.paintTimes.length > 0 && now - this.paintTimes[0] > 2000) {
        this.paintTimes.shift();
      }
    }
  }

  paintPaths(ctx, scale) {
    for (const [id, p] of this.paths) {
      if (!(id in this.robots)) continue;
      const sel = id === this.selected;
      const colour = this.colour(id);
      if (this.layers.path && p.path) {
        ctx.setLineDash([6 / scale, 5 / scale]);
        ctx.strokeStyle = 'rgba(255, 255, 255, 0.9)';
        ctx.lineWidth = (sel ? 2.5 : 1.5) / scale;
        ctx.stroke(p.path);
        ctx.setLineDash([]);
      }
      if (this.layers.trajectory && p.trajectory) {
        ctx.strokeStyle = 'rgba(10, 14, 18, 0.55)';
        ctx.lineWidth = (sel ? 5 : 3.5) / scale;
        ctx.stroke(p.trajectory);
        ctx.strokeStyle = colour;
        ctx.lineWidth = (sel ? 2.5 : 1.5) / scale;
        ctx.stroke(p.trajectory);
      }
    }
  }

  paintRobots(ctx, scale, t) {
    const labels = [];
    for (const [id, r] of Object.entries(this.robots)) {
      const colour = this.colour(id);
      const sel = id === this.selected;
      if (r.goal) paintGoal(ctx, r.goal, colour, scale, sel);
      if (!r.pose) continue;
      const [x, y, yaw] = r.pose;
      const rad = r.radius > 0 ? r.radius : 0.1;
      if (sel) {
        ctx.beginPath();
        ctx.arc(x, y, rad + 5 / scale, 0, 2 * Math.PI);
        ctx.strokeStyle = 'rgba(255, 255, 255, 0.95)';
        ctx.lineWidth = 2.5 / scale;
        ctx.stroke();
      }
      ctx.beginPath();
      ctx.arc(x, y, rad, 0, 2 * Math.PI);
      ctx.fillStyle = withAlpha(colour, sel ? 0.35 : 0.2);
      ctx.fill();
      ctx.strokeStyle = colour;
      ctx.lineWidth = (sel ? 3 : 2) / scale;
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(x, y);
      ctx.lineTo(x + rad * Math.cos(yaw), y + rad * Math.sin(yaw));
      ctx.strokeStyle = '#ffffff';
      ctx.lineWidth = 2.5 / scale;
      ctx.stroke();
      labels.push([id, x, y + rad, colour, sel]);
    }
    // Labels in pixel space (the map transform flips y, which would mirror the text).
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.font = '600 12px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'bottom';
    for (const [id, x, y, colour, sel] of labels) {
      const px = t[0] * x + t[4];
      const py = t[3] * y + t[5] - 8;
      ctx.lineWidth = 3;
      ctx.strokeStyle = 'rgba(10, 14, 18, 0.8)';
      ctx.strokeText(id, px, py);
      ctx.fillStyle = sel ? '#ffffff' : colour;
      ctx.fillText(id, px, py);
    }
    ctx.setTransform(...t);
  }

  /** Frames painted per second over the last two seconds. */
  rate() {
    const n = this.paintTimes.length;
    if (n < 4 || performance.now() - this.paintTimes[n - 1] > 2000) return 0;
    const span = this.paintTimes[n - 1] - this.paintTimes[0];
    return span > 0 ? (1000 * (n - 1)) / span : 0;
  }
}
