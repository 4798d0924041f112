// Runs Ten Minute Physics' FLIP (matthias-research/pages, tenMinutePhysics/18-flip.html) headless in
// Node on a given dam break, and prints its simulated seconds per wall second as one JSON line.
//
//   node benchmarks/peer/flip_peer.mjs PATH/18-flip.html WIDTH HEIGHT COL_W COL_H CELL T0 T1  (benchmarks/flip_peer.py)
//
// Nothing of the peer is copied here: its FlipFluid class is read from the file given, at run time,
// and run with the settings of its own demo (dt 1/60, 50 pressure iterations, 2 separation
// iterations, FLIP ratio 0.9, over-relaxation 1.9, drift compensation on). The scene is laid out as
// its setupScene lays its own: a solid border one cell thick on the left, right and floor, the
// particles of radius 0.3 cells on a hexagonal lattice in the column.
import { readFileSync } from "node:fs";

const [path, W, H, colW, colH, cell, t0, t1] = process.argv.slice(2);
const html = readFileSync(path, "utf8");
const begin = html.indexOf("class FlipFluid");
const end = html.indexOf("// ----------------- end of simulator");
if (begin < 0 || end < 0) throw new Error(`${path}: no FlipFluid class found`);
const FLUID_CELL = 0, AIR_CELL = 1, SOLID_CELL = 2;  // as the peer's page defines them
const clamp = (x, lo, hi) => (x < lo ? lo : x > hi ? hi : x);
const scene = { obstacleVelX: 0.0, obstacleVelY: 0.0 };
// The class reads the page's globals `scene` and `f` (the fluid): both are given here.
const load = new Function("FLUID_CELL", "AIR_CELL", "SOLID_CELL", "clamp", "scene",
  `var f; const cls = (${html.slice(begin, end).trim()}); return [cls, (x) => { f = x; }];`);
const [Cls, setF] = load(FLUID_CELL, AIR_CELL, SOLID_CELL, clamp, scene);

const h = Number(cell);
const tankW = Number(W) + 2 * h, tankH = Number(H) + h;  // the walls' cells outside the interior
const r = 0.3 * h, dx = 2 * r, dy = Math.sqrt(3) / 2 * dx;
const numX = Math.floor((Number(colW) - 2 * r) / dx) + 1;
const numY = Math.floor((Number(colH) - 2 * r) / dy) + 1;
const fluid = new Cls(1000.0, tankW, tankH, h, r, numX * numY);
setF(fluid);
fluid.numParticles = numX * numY;
let p = 0;
for (let i = 0; i < numX; i++)
  for (let j = 0; j < numY; j++) {
    fluid.particlePos[p++] = h + r + dx * i + (j % 2 === 0 ? 0 : r);
    fluid.particlePos[p++] = h + r + dy * j;
  }
const n = fluid.fNumY;
for (let i = 0; i < fluid.fNumX; i++)
  for (let j = 0; j < fluid.fNumY; j++)
    fluid.s[i * n + j] = i === 0 || i === fluid.fNumX - 1 || j === 0 ? 0.0 : 1.0;

const dt = 1 / 60;
const step = () => fluid.simulate(dt, -9.81, 0.9, 50, 2, 1.9, true, true, 1e9, 1e9, 0.0);
let t = 0;
while (t < Number(t0) - 1e-9) { step(); t += dt; }
const start = process.hrtime.bigint();
let steps = 0;
while (t < Number(t1) - 1e-9) { step(); t += dt; steps++; }
const wall = Number(process.hrtime.bigint() - start) * 1e-9;
let maxY = 0;
for (let i = 0; i < fluid.numParticles; i++) maxY = Math.max(maxY, fluid.particlePos[2 * i + 1]);
console.log(JSON.stringify({ particles: fluid.numParticles, cells: [fluid.fNumX, fluid.fNumY], steps,
  simulated: steps * dt, wall, sim_seconds_per_wall_second: steps * dt / wall, dt }));
