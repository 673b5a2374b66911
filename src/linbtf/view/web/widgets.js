// A hemisphere of directions drawn in the azimuthal-equidistant projection (the interpolation's
// own plane): the measured directions, their triangulation, the current direction and the
// measured directions that take part in its interpolation (dot area ~ weight). Drag to set.

const HALF_PI = Math.PI / 2;

export class HemisphereWidget {
  /**
   * @param canvas   a square <canvas>
   * @param label    "light" or "view"
   * @param sets     [{points, triangles}] the measured direction sets (to_dict() of each)
   * @param onChange called with [theta, phi] in degrees while dragging
   */
  constructor(canvas, label, sets, onChange) {
    this.canvas = canvas;
    this.label = label;
    this.sets = sets;
    this.set = 0;
    this.current = [0, 0];
    this.active = [];  // [{index, weight}] into this.sets[this.set].points
    const drag = (e) => {
      if (e.buttons !== 1 && e.type !== "pointerdown") return;
      const r = canvas.getBoundingClientRect();
      const [x, y] = this.toPlane((e.clientX - r.left) / r.width, (e.clientY - r.top) / r.height);
      let theta = Math.hypot(x, y);
      const phi = (Math.atan2(y, x) * 180) / Math.PI;
      theta = Math.min(theta, HALF_PI);
      onChange([(theta * 180) / Math.PI, phi]);
    };
    canvas.addEventListener("pointerdown", (e) => { canvas.setPointerCapture(e.pointerId); drag(e); });
    canvas.addEventListener("pointermove", drag);
  }

  // Canvas fractions <-> projected plane (x right, y up), the disk of radius pi/2 filling it.
  toPlane(fx, fy) { return [(fx * 2 - 1) * HALF_PI * 1.05, (1 - fy * 2) * HALF_PI * 1.05]; }
  toCanvas(x, y) {
    const s = this.canvas.width / 2;
    return [s + (x / (HALF_PI * 1.05)) * s, s - (y / (HALF_PI * 1.05)) * s];
  }

  update(current, set, active) {
    this.current = current;
    this.set = set;
    this.active = active;
    this.draw();
  }

  draw() {
    const c = this.canvas.getContext("2d");
    const s = this.canvas.width;
    c.fillStyle = "#111";
    c.fillRect(0, 0, s, s);
    const [cx, cy] = this.toCanvas(0, 0);
    const radius = this.toCanvas(HALF_PI, 0)[0] - cx;
    c.strokeStyle = "#444";
    for (const deg of [30, 60, 90]) {
      c.beginPath();
      c.arc(cx, cy, (radius * deg) / 90, 0, 2 * Math.PI);
      c.stroke();
    }
    const { points, triangles } = this.sets[this.set];
    c.strokeStyle = "#2c3e50";
    for (const t of triangles) {
      c.beginPath();
      t.forEach((i, k) => { const [x, y] = this.toCanvas(...points[i]); k ? c.lineTo(x, y) : c.moveTo(x, y); });
      c.closePath();
      c.stroke();
    }
    c.fillStyle = "#7f8c8d";
    for (const p of points) {
      const [x, y] = this.toCanvas(...p);
      c.fillRect(x - 1, y - 1, 2, 2);
    }
    c.fillStyle = "#f39c12";
    for (const { index, weight } of this.active) {
      const [x, y] = this.toCanvas(...points[index]);
      c.beginPath();
      c.arc(x, y, 2 + 6 * Math.sqrt(weight), 0, 2 * Math.PI);
      c.fill();
    }
    const t = (this.current[0] * Math.PI) / 180, p = (this.current[1] * Math.PI) / 180;
    const [x, y] = this.toCanvas(t * Math.cos(p), t * Math.sin(p));
    c.strokeStyle = "#fff";
    c.lineWidth = 2;
    c.beginPath();
    c.moveTo(x - 7, y); c.lineTo(x + 7, y); c.moveTo(x, y - 7); c.lineTo(x, y + 7);
    c.stroke();
    c.lineWidth = 1;
    c.fillStyle = "#ddd";
    c.font = "12px sans-serif";
    c.fillText(`${this.label} θ ${this.current[0].toFixed(1)}° φ ${this.current[1].toFixed(1)}°`, 6, 14);
  }
}
