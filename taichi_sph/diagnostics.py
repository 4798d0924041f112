"""Per-frame statistics and the divergence check, in one reduction over the particles."""
import math

import taichi as ti

# Past this mean density (in ρ0) the fluid is no liquid: a state of an overfilled container or of a
# blown-up step, which ends a run as diverged. Resting and splashing scenes stay within a few percent.
MAX_MEAN_DENSITY = 2.0


@ti.data_oriented
class Diagnostics:
    def __init__(self, particles, lower, upper, rest_density: float, mass: float):
        self.particles = particles
        self.lower = [float(a) for a in lower]
        self.upper = [float(a) for a in upper]
        self.rest_density = rest_density
        self.mass = mass
        self.sums = ti.field(ti.f32, 3)  # kinetic energy, Σρ, Σ compression
        self.maxima = ti.field(ti.f32, 2)  # max compression, max speed
        self.bad = ti.field(ti.i32, 2)  # non-finite particles, particles outside the box
        self.first_bad = ti.field(ti.i32, ())

    @ti.kernel
    def _reduce(self) -> ti.types.vector(7, ti.f32):
        """The sums, the maxima and the bad counts, returned (f32, which every backend has: a count
        is exact below 2^24, and any count above 0 reads as one): a to_numpy per field would compile
        a kernel of its own for each, and cost a launch each."""
        for k in ti.static(range(3)):
            self.sums[k] = 0.0
        for k in ti.static(range(2)):
            self.maxima[k] = 0.0
            self.bad[k] = 0
        self.first_bad[None] = -1
        rho0 = self.rest_density
        for i in range(self.particles.n[None]):
            x, v, rho = self.particles.x[i], self.particles.v[i], self.particles.density[i]
            finite = rho == rho and ti.abs(rho) < 1e30
            for a in ti.static(range(self.particles.dim)):
                finite = finite and x[a] == x[a] and v[a] == v[a] and ti.abs(x[a]) < 1e30 and ti.abs(v[a]) < 1e30
            if not finite:
                ti.atomic_add(self.bad[0], 1)
                ti.atomic_max(self.first_bad[None], self.particles.id[i])
            else:
                outside = False
                for a in ti.static(range(self.particles.dim)):
                    if x[a] < self.lower[a] or x[a] > self.upper[a]:
                        outside = True
                if outside:
                    ti.atomic_add(self.bad[1], 1)
                    ti.atomic_max(self.first_bad[None], self.particles.id[i])
                speed2 = v.dot(v)
                compression = ti.max(rho - rho0, 0.0) / rho0
                self.sums[0] += 0.5 * self.mass * speed2
                self.sums[1] += rho
                self.sums[2] += compression
                ti.atomic_max(self.maxima[0], compression)
                ti.atomic_max(self.maxima[1], ti.sqrt(speed2))
        return ti.Vector([self.sums[0], self.sums[1], self.sums[2], self.maxima[0], self.maxima[1],
                          self.bad[0], self.bad[1]], ti.f32)

    def compute(self) -> dict:
        """Statistics of the live particles, plus `problem`: None, or what went wrong."""
        out = self._reduce()
        n = max(self.particles.count, 1)
        sums, maxima, bad = out[0:3], out[3:5], [int(out[5]), int(out[6])]
        stats = {
            "kinetic_energy": float(sums[0]),
            "mean_density": float(sums[1]) / n,
            "mean_density_error": float(sums[2]) / n,
            "max_density_error": float(maxima[0]),
            "max_speed": float(maxima[1]),
            "problem": None,
        }
        if bad[0]:
            stats["problem"] = f"{bad[0]} particle(s) with a non-finite position, velocity or density " \
                               f"(e.g. particle {self.first_bad[None]})"
        elif bad[1]:
            stats["problem"] = f"{bad[1]} particle(s) outside the domain (e.g. particle {self.first_bad[None]})"
        elif not all(math.isfinite(v) for v in (stats["kinetic_energy"], stats["mean_density"])):
            stats["problem"] = "non-finite kinetic energy or density"
        elif stats["mean_density"] > MAX_MEAN_DENSITY * self.rest_density:
            stats["problem"] = (f"the mean density is {stats['mean_density']:.6g} kg/m³, "
                                f"{stats['mean_density'] / self.rest_density:.3g} times the rest density, "
                                f"past the bound of {MAX_MEAN_DENSITY:g} (the fluid is compressed beyond any "
                                f"liquid's: too much fluid for its container, or too long a step)")
        return stats
