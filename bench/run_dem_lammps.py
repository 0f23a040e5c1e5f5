#!/usr/bin/python3
"""libct's DEM and LAMMPS side by side on the same pour, in one run (issue 15 item 3).

What it measures, for both codes on the same machine in the same run (interleaved: libct, LAMMPS, libct, ...):
  * the pour of bench_dem pour (ct/dem/pour.hpp): N hexapods (d = 3 mm, L given) of polypropylene (E = 1.5 GPa x
    softening, nu = 0.43, mu = 0.3, rho = 900 kg/m^3, restitution 0.6) released n_per_release at a time every
    0.12 s, at rest, at random orientations (uniform on SO(3)), centres 0.18 m above the floor at random points of
    the disc of radius R - L/2, into a tube of radius R = 48 mm (acrylic wall, E = 3 GPa, nu = 0.35, wall
    restitution 0.6, wall mu = the particle mu) with a floor at z = 0, under g = 9.81 m/s^2;
    libct: build/bench/bench_dem pour (exact capsules, Hertz-Mindlin with history, NO_SQUISH rigid bodies);
    LAMMPS (Debian's `lmp`): each hexapod a rigid clump of three orthogonal lines of overlapping spheres of
    diameter d (fix rigid/nve/small, NO_SQUISH), pair granular hertz + mindlin + tsuji damping, fix wall/gran
    for the floor (zplane) and the tube (zcylinder), fix gravity; the same particle count, release schedule,
    time step rule, modulus and simulated duration (LAMMPS runs exactly as long as libct's pour ran);
  * CPU seconds: libct's = its child process's (getrusage RUSAGE_CHILDREN delta: start-up and its packing-fraction
    evaluation included); LAMMPS's = its process's own CPU (getrusage RUSAGE_SELF through LAMMPS's python command,
    start-up and input parsing included) at the end of libct's simulated duration; LAMMPS then runs on (phase B,
    fix halt) until its bed is settled by libct's criterion or libct's max time, for the time to a settled bed;
    particle-steps per CPU-second and CPU seconds per simulated second over the common duration; libct's
    advantage = LAMMPS CPU s per simulated s / libct CPU s per simulated s; wall seconds (libct: its process;
    LAMMPS: the sum of its run loops over the common duration);
  * the packing fraction, bulk (solid fraction of the slab z in [H/4, 3H/4] by 2e5 Halton points tested against
    the capsule hexapods) and to the top (N V / (pi R^2 H), H = highest surface point), both with libct's
    definitions (ct/dem/pour.hpp, libct/src/dem/pour.cpp) and libct's hexapod volume V (the capsule union): for
    LAMMPS each body's centre and orientation are reconstructed from its atoms in the final dump (Kabsch);
  * a single head-on collision (the sphere case of bench_dem sweep: two 9.5 mm acrylic spheres at 1 m/s, e set
    0.6; undamped for the overlap): restitution error and peak-overlap error against Hertz, libct from
    `bench_dem sweep` (dt/t_c = 0.2 ... 0.01), LAMMPS from a two-atom input at the same dt/t_c and at the
    dt/t_c of its pour step. The collision is scale-free (e and delta_max/delta_Hertz depend only on the damping
    ratio and dt/t_c), so the sweep's sphere case stands for the pour's arm contacts at the same dt/t_c.

LAMMPS model choices (all printed by the run):
  * arm spheres: centre sphere plus n per half arm at spacing h/n <= spacing_d x d (default d/2, as the paper's
    clumps), h = L/2 - d/2, so the tips reach L/2 like the capsules; the atoms' masses follow a quadratic profile
    along the arm chosen so that the body's mass AND moment of inertia equal libct's (union volume x rho;
    isotropic I) -- no mismatch left there; the clump's geometric volume (union of spheres) is smaller than the
    capsules' and its surface has grooves (printed);
  * normal: hertz with k_n = 4/3 E* (E* = 1/((1-nu_a^2)/E_a + (1-nu_b^2)/E_b), as libct), damping tsuji, whose
    force -c sqrt(m* k_n a) v_n has libct's delta^(1/4) form; LAMMPS computes c from its input "restitution" by
    Tsuji's polynomial, which gives e = 0.717 for an input of 0.6; the input is instead set to the root of that
    polynomial at libct's exact c = 2 sqrt(3/2) zeta(e) (ct/dem/hertz_mindlin.hpp), so the two contact laws are
    the same law (the collision check also reports LAMMPS with the plain 0.6 input); limit_damping keeps the
    normal force >= 0 as libct does; tangential mindlin with k_t = 8 G*, x_gammat = 2 sqrt(G*/E*) (libct damps
    the tangential spring with the same zeta), Coulomb mu;
  * walls: the same law with the particle/acrylic E*, G*; LAMMPS's zcylinder uses R_eff = r 2R/(2R - r) (a
    concave-wall correction libct does not make), so the tube's k_n and k_t are scaled by sqrt(1 - r/(2R)) to give
    libct's flat-wall contact (checked: the peak overlap of a sphere hitting the tube then equals the floor's to
    1e-4); Debian's LAMMPS (20220106 = stable 29 Sep 2021 update 2) fix wall/gran converts the tsuji coefficient
    again at every `run` (a sphere bouncing on the floor in three successive runs of one input: e = 0.70, 0.40,
    0.73), so the wall fixes are re-defined before each run, which drops the wall contacts' tangential springs at
    each release (every 0.12 s);
  * releases: a `run` per release interval; before each, the batch is made with create_atoms ... mol (create_atoms
    does not add bodies to an existing fix rigid/small), then fix rigid/nve/small is re-defined over all atoms
    (velocities and angular momenta carry over through the atoms);
  * time step: the same rule as libct (min(rayleigh_fraction T_R, t_c(v_max)/steps_per_collision), the usual
    fraction of the Rayleigh time of a d-sphere and of the Hertz time of two arm contacts at the fall speed);
  * neighbour skin d/2 (libct's default skin; LAMMPS's SI default, 1 mm, ran 35 % slower on the default pour),
    exclude molecule/intra (no force between the atoms of one body), 1 MPI rank, OMP_NUM_THREADS=1.
Mismatches left (model, not set-up): the clump's arms are bumpy and hold less volume than capsules (both printed),
and every touching sphere pair is its own Hertz contact: two parallel arms or an arm lying on the floor make up to
2n+1 contacts where libct has one per capsule pair (or per capsule end point on a wall), so lying and parallel
contacts are stiffer and rub differently; the release draws follow libct's distributions but are not libct's draws
(another realisation of the same pour: the packing fractions differ by the run-to-run spread, ~0.01 at 250
particles); the wall springs reset at each release (above); LAMMPS's tube acts at any height (libct's up to 0.30 m:
no particle gets there). Without LAMMPS's PYTHON package there is no phase B and LAMMPS's CPU is its child's.

Command (the default pour: alpha = 10, 40 particles, real modulus):
  /usr/bin/python3 bench/run_dem_lammps.py            # add --install to apt-get install lammps when missing
  /usr/bin/python3 bench/run_dem_lammps.py --paper    # the paper's 250-particle alpha = 10 pour (~1 h for LAMMPS)
Options: --L-mm --n --per-release --softening --max-time-s --seed --rounds --spacing-d --min-ratio X (exit 1 when
libct's advantage in CPU s per simulated s is below X) --workdir DIR (keep the LAMMPS files) --bench-dem PATH.
Prints a table and one JSON line; exits 0 (or with "SKIP" when lmp is missing without --install), 1 when a run
fails, a needed LAMMPS package is missing, or --min-ratio is not met.
"""
import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.spatial import cKDTree

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
G_M_S2 = 9.81

# Materials of ct/dem/hertz_mindlin.hpp (E_pa, nu, mu, rho_kg_m3).
POLYPROPYLENE = dict(E_pa=1.5e9, nu=0.43, mu=0.3, rho_kg_m3=900.0)
ACRYLIC = dict(E_pa=3.0e9, nu=0.35, mu=0.36, rho_kg_m3=1180.0)

# Pour protocol of ct/dem/pour.hpp (PourOptions defaults).
TUBE_RADIUS_M = 0.048
RELEASE_INTERVAL_S = 0.12
RELEASE_HEIGHT_M = 0.18
CHECK_INTERVAL_S = 0.005
RESTITUTION = 0.6
WALL_RESTITUTION = 0.6


# ----------------------------------------------------------------------------------------------------------------
# Contact mechanics (the formulas of ct/dem/hertz_mindlin.hpp and timestep.hpp, evaluated here)

def e_star_pa(a, b):
    return 1.0 / ((1 - a["nu"] ** 2) / a["E_pa"] + (1 - b["nu"] ** 2) / b["E_pa"])


def g_star_pa(a, b):
    return 1.0 / (2 * (2 - a["nu"]) * (1 + a["nu"]) / a["E_pa"] + 2 * (2 - b["nu"]) * (1 + b["nu"]) / b["E_pa"])


def dimensionless_collision(c):
    """x'' = -max(0, x^1.5 + c x^0.25 x'), x(0) = 0, x'(0) = 1: returns (restitution, duration, x_max)."""
    def rhs(_, y):
        x, v = y
        if x <= 0:
            return [v, 0.0]
        return [v, -max(x ** 1.5 + c * x ** 0.25 * v, 0.0)]

    def back_to_zero(_, y):
        return y[0]
    back_to_zero.terminal = True
    back_to_zero.direction = -1
    s = solve_ivp(rhs, (0.0, 100.0), [1e-14, 1.0], events=back_to_zero, rtol=1e-11, atol=1e-14, max_step=0.005)
    if s.t_events[0].size:
        return -s.y_events[0][0][1], s.t_events[0][0], float(np.max(s.y[0]))
    return -s.y[1][-1], s.t[-1], float(np.max(s.y[0]))


def damping_c_for_restitution(e):
    """c = 2 sqrt(3/2) zeta of libct's law (the same ODE libct inverts) for restitution e."""
    if e >= 1.0:
        return 0.0
    return brentq(lambda c: dimensionless_collision(c)[0] - e, 1e-6, 20.0, xtol=1e-13)


def tsuji_polynomial(e):
    """LAMMPS pair granular / fix wall/gran: the damping coefficient c it makes of a tsuji input e."""
    return 1.2728 - 4.2783 * e + 11.087 * e ** 2 - 22.348 * e ** 3 + 27.467 * e ** 4 - 18.022 * e ** 5 + 4.8218 * e ** 6


def tsuji_input_for(c):
    return brentq(lambda e: tsuji_polynomial(e) - c, 1e-3, 1.0, xtol=1e-14)


TAU_C = None


def hertz_collision_time_s(E_eff_pa, R_eff_m, m_eff_kg, v_m_s):
    global TAU_C
    if TAU_C is None:
        TAU_C = dimensionless_collision(0.0)[1]
    k = 4.0 / 3.0 * E_eff_pa * math.sqrt(R_eff_m)
    return TAU_C * (m_eff_kg / k) ** 0.4 * v_m_s ** -0.2


def rayleigh_time_s(radius_m, mat, softening):
    G = softening * mat["E_pa"] / (2 * (1 + mat["nu"]))
    return math.pi * radius_m * math.sqrt(mat["rho_kg_m3"] / G) / (0.1631 * mat["nu"] + 0.8766)


def hertz_peak_overlap_m(E_eff_pa, R_eff_m, m_eff_kg, v_m_s):
    return (15 * m_eff_kg * v_m_s ** 2 / (16 * E_eff_pa * math.sqrt(R_eff_m))) ** 0.4


# ----------------------------------------------------------------------------------------------------------------
# The hexapod (ct/particle.hpp): union of three orthogonal capsules of diameter d, tip to tip L

def hexapod_volume_m3(d_m, L_m):
    """libct's volume_mm3 for the (+x, -x, ...) hexapod: inclusion-exclusion (L >= 2d) else the radial integral."""
    r, h = d_m / 2, (L_m - d_m) / 2
    if h >= r:
        capsule = math.pi * r * r * 2 * h + 4.0 / 3.0 * math.pi * r ** 3
        return 3 * capsule - 16 * r ** 3 + (16 - 8 * math.sqrt(2)) * r ** 3
    return radial_moments_m(d_m, L_m)[0]


def radial_moments_m(d_m, L_m, n_theta=600, n_phi=1200):
    """Integral over directions of rho^3/3 (volume) and rho^5/5 (integral of |p|^2) for the star-shaped union."""
    r, h = d_m / 2, (L_m - d_m) / 2
    x, w = np.polynomial.legendre.leggauss(n_theta)
    phi = 2 * np.pi * (np.arange(n_phi) + 0.5) / n_phi
    ct = x[:, None]
    st = np.sqrt(1 - ct ** 2)
    u = [st * np.cos(phi)[None, :], st * np.sin(phi)[None, :], np.broadcast_to(ct, (n_theta, n_phi))]
    rho = np.full((n_theta, n_phi), r)
    for axis in range(3):
        for sign in (1.0, -1.0):
            c = sign * u[axis]
            s2 = np.clip(1 - c * c, 0, None)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_wall = np.where(s2 > 0, r / np.sqrt(s2), np.inf)
            t_cap = c * h + np.sqrt(np.clip(r * r - h * h * s2, 0, None))
            exit_t = np.where(t_wall * c <= h, t_wall, t_cap)
            rho = np.maximum(rho, np.where(c <= 0, r, exit_t))
    wgt = w[:, None] * 2 * np.pi / n_phi
    return float((wgt * rho ** 3 / 3).sum()), float((wgt * rho ** 5 / 5).sum())


def hexapod_inertia_kg_m2(d_m, L_m, mass_kg):
    """Isotropic moment of inertia of the union at uniform density: (2/3) integral |p|^2 rho (libct's)."""
    vol, m2 = radial_moments_m(d_m, L_m)
    return mass_kg * (2.0 / 3.0) * m2 / vol


def clump(d_m, L_m, spacing_d, mass_kg, inertia_kg_m2):
    """Atoms of the LAMMPS clump: body-frame positions, masses (quadratic profile matching M and I), spacing."""
    r, h = d_m / 2, (L_m - d_m) / 2
    n = max(1, math.ceil(h / (spacing_d * d_m) - 1e-9))
    s = h / n
    k = np.arange(1, n + 1)
    # masses a + b k^2 (k = 0 the centre atom): sum = M, sum m (y^2 + z^2) + 0.4 m r^2 = I
    A = np.array([[1 + 6 * n, 6 * (k ** 2).sum()],
                  [4 * s * s * (k ** 2).sum(), 4 * s * s * (k ** 4).sum()]])
    rhs = np.array([mass_kg, inertia_kg_m2 - 0.4 * r * r * mass_kg])
    a, b = np.linalg.solve(A, rhs)
    if a <= 0 or a + b * n * n <= 0:
        raise SystemExit(f"clump: no positive mass profile gives libct's inertia (a={a}, b={b})")
    pos, mass = [(0.0, 0.0, 0.0)], [a]
    for axis in range(3):
        for sign in (1.0, -1.0):
            for kk in k:
                p = [0.0, 0.0, 0.0]
                p[axis] = sign * kk * s
                pos.append(tuple(p))
                mass.append(a + b * kk * kk)
    pos, mass = np.array(pos), np.array(mass)
    # the clump's own geometry: union volume of the spheres along one full axis (neighbours overlap by a lens)
    lens = math.pi * (4 * r + s) * (2 * r - s) ** 2 / 12 if s < 2 * r else 0.0
    sphere = 4.0 / 3.0 * math.pi * r ** 3
    line = sphere + 2 * n * (sphere - lens)  # valid while s >= r (spheres two apart do not overlap)
    groove_m = r - math.sqrt(max(0.0, r * r - (s / 2) ** 2))
    return dict(pos_m=pos, mass_kg=mass, spacing_m=s, atoms=len(pos), per_half_arm=n,
                line_volume_m3=line, groove_depth_m=groove_m,
                inertia_uniform_kg_m2=float(mass_kg / len(pos) * (4 * s * s * (k ** 2).sum() + 0.4 * r * r * len(pos))))


# ----------------------------------------------------------------------------------------------------------------
# Packing fraction with libct's definitions (ct/dem/pour.hpp packing_fraction)

def halton(idx, base):
    idx = idx.astype(np.int64).copy()
    f = np.ones(idx.shape)
    out = np.zeros(idx.shape)
    while np.any(idx > 0):
        f /= base
        out += f * (idx % base)
        idx //= base
    return out


def packing_fraction(centres_m, rotations, d_m, L_m, tube_radius_m, n_samples=200000):
    r, h = d_m / 2, (L_m - d_m) / 2
    top = 0.0
    for c, R in zip(centres_m, rotations):
        for axis in range(3):
            for sign in (1.0, -1.0):
                top = max(top, (c + sign * h * R[:, axis])[2] + r)
    vol = len(centres_m) * hexapod_volume_m3(d_m, L_m)
    to_top = vol / (math.pi * tube_radius_m ** 2 * top)
    k = np.arange(1, n_samples + 1)
    rr = tube_radius_m * np.sqrt(halton(k, 2))
    th = 2 * np.pi * halton(k, 3)
    z0, z1 = 0.25 * top, 0.75 * top
    pts = np.stack([rr * np.cos(th), rr * np.sin(th), z0 + (z1 - z0) * halton(k, 5)], axis=1)
    inside = np.zeros(n_samples, bool)
    tree = cKDTree(pts)
    for c, R in zip(centres_m, rotations):
        idx = np.array(tree.query_ball_point(c, L_m / 2), dtype=np.int64)
        if idx.size == 0:
            continue
        q = (pts[idx] - c) @ R  # body frame
        q2 = (q * q).sum(axis=1)
        best = q2.copy()  # the centre
        for axis in range(3):
            a = np.abs(q[:, axis])
            along = np.minimum(a, h)
            best = np.minimum(best, q2 - a * a + (a - along) ** 2)
        inside[idx[best < r * r]] = True
    return dict(bulk=float(inside.mean()), to_top=float(to_top), height_m=float(top))


def poses_from_dump(path, template_m):
    """Centres and rotations (columns = body axes) of each molecule from a LAMMPS dump 'id mol x y z' sorted by id."""
    with open(path) as f:
        lines = f.read().splitlines()
    start = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS")) + 1
    data = np.array([[float(v) for v in l.split()] for l in lines[start:] if l.strip()])
    data = data[np.argsort(data[:, 0])]
    centres, rots = [], []
    for mol in np.unique(data[:, 1]):
        x = data[data[:, 1] == mol][:, 2:5]
        if len(x) != len(template_m):
            raise RuntimeError(f"molecule {mol:g} has {len(x)} atoms, the template {len(template_m)}")
        c = x.mean(axis=0)
        H = template_m.T @ (x - c)
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        centres.append(c)
        rots.append(R)
    return np.array(centres), rots


# ----------------------------------------------------------------------------------------------------------------
# Child processes

def run_child(cmd, cwd=None, log_path=None):
    env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if log_path:
        with open(log_path, "w") as f:
            f.write(p.stdout)
            f.write(p.stderr)
    return p, cpu, wall


def ensure_lammps(install):
    lmp = shutil.which("lmp")
    if lmp is None:
        if not install:
            print("SKIP: lammps not installed (apt-get install lammps, or --install)")
            sys.exit(0)
        cmd = ["apt-get", "install", "-y", "--no-install-recommends", "lammps"]
        if os.geteuid() != 0:
            cmd = ["sudo"] + cmd
        print("installing LAMMPS:", " ".join(cmd), flush=True)
        if subprocess.run(cmd).returncode != 0:
            print("FAIL: apt-get install lammps failed")
            sys.exit(1)
        lmp = shutil.which("lmp")
        if lmp is None:
            print("FAIL: lammps installed but no lmp on PATH")
            sys.exit(1)
    out = subprocess.run([lmp, "-h"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True).stdout
    m = re.search(r"Installed packages:\s*\n(.*?)\n\s*\n", out, re.S)
    pkgs = set(m.group(1).split()) if m else set()
    missing = [p for p in ("GRANULAR", "RIGID") if p not in pkgs]
    version = re.search(r"Parallel Simulator - (.*)", out)
    if missing:
        print(f"FAIL: {lmp} lacks the LAMMPS package(s) {', '.join(missing)} (installed: {' '.join(sorted(pkgs))})")
        sys.exit(1)
    return lmp, version.group(1).strip() if version else "unknown", "PYTHON" in pkgs


# ----------------------------------------------------------------------------------------------------------------
# The model both codes run

def model(args):
    d_m, L_m = 3e-3, args.L_mm * 1e-3
    mat = POLYPROPYLENE
    r = d_m / 2
    vol = hexapod_volume_m3(d_m, L_m)
    mass = vol * mat["rho_kg_m3"]
    inertia = hexapod_inertia_kg_m2(d_m, L_m, mass)
    s = args.softening
    E_pp, G_pp = s * e_star_pa(mat, mat), s * g_star_pa(mat, mat)
    E_pw, G_pw = s * e_star_pa(mat, ACRYLIC), s * g_star_pa(mat, ACRYLIC)
    v_max = 1.1 * math.sqrt(2 * G_M_S2 * RELEASE_HEIGHT_M)
    T_R = rayleigh_time_s(r, mat, s)
    t_c = hertz_collision_time_s(E_pp, 0.5 * r, 0.5 * mass, v_max)
    dt_rule = lambda rf, spc: min(rf * T_R, t_c / spc)
    c_pp = damping_c_for_restitution(RESTITUTION)
    c_pw = damping_c_for_restitution(WALL_RESTITUTION)
    return dict(d_m=d_m, L_m=L_m, r_m=r, volume_m3=vol, mass_kg=mass, inertia_kg_m2=inertia, mat=mat,
                E_pp_pa=E_pp, G_pp_pa=G_pp, E_pw_pa=E_pw, G_pw_pa=G_pw, v_max_m_s=v_max, T_R_s=T_R, t_c_s=t_c,
                dt_rule=dt_rule, c_pp=c_pp, c_pw=c_pw,
                tsuji_in_pp=tsuji_input_for(c_pp), tsuji_in_pw=tsuji_input_for(c_pw),
                settle_ke_j=1e-4 * mass * G_M_S2 * d_m,
                fall_time_s=math.sqrt(2 * RELEASE_HEIGHT_M / G_M_S2) + 0.05)


def release_schedule(m, args, dt_s, total_steps, rng):
    """libct's loop (pour.cpp): chunks to the next check (every 5 ms) or release, a release at the first chunk end
    at or after each multiple of 0.12 s while fewer than n are in; a batch is n_per_release draws of which those
    that find no free place in 200 tries are dropped (so more releases may follow). Returns [(step, batch)]."""
    releases, step, n_in, next_rel = [], 0, 0, 0.0
    while step < total_steps:
        t = step * dt_s
        if n_in < args.n and t >= next_rel - 1e-12:
            batch = release_positions(m, min(args.per_release, args.n - n_in), rng)
            releases.append((step, batch))
            n_in += len(batch)
            next_rel += RELEASE_INTERVAL_S
        t_next = t + CHECK_INTERVAL_S
        if n_in < args.n:
            t_next = min(t_next, next_rel)
        step += max(1, math.ceil((t_next - t) / dt_s - 1e-9))
    return [(s0, b) for s0, b in releases if b]


def release_positions(m, count, rng):
    """One batch: centres on the disc of radius R - L/2 at the release height, no two bounding spheres overlapping
    (up to 200 draws each, as libct), orientations uniform on SO(3) (normalised 4D Gaussian quaternion)."""
    rb = m["L_m"] / 2
    rdisc = TUBE_RADIUS_M - rb
    out = []
    for _ in range(count):
        for _attempt in range(200):
            rr = rdisc * math.sqrt(rng.uniform())
            th = 2 * math.pi * rng.uniform()
            x = np.array([rr * math.cos(th), rr * math.sin(th), RELEASE_HEIGHT_M])
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            if all(np.sum((x - o[0]) ** 2) >= 4 * rb * rb for o in out):
                out.append((x, q))
                break
    return out


def axis_angle_deg(q):
    w, v = q[0], q[1:]
    if w < 0:
        w, v = -w, -v
    s = np.linalg.norm(v)
    if s < 1e-15:
        return 0.0, np.array([1.0, 0.0, 0.0])
    return math.degrees(2 * math.atan2(s, w)), v / s


def write_molecule(path, cl, d_m):
    with open(path, "w") as f:
        f.write("# libct hexapod as a LAMMPS clump (bench/run_dem_lammps.py)\n\n")
        f.write(f"{cl['atoms']} atoms\n\nCoords\n\n")
        for i, p in enumerate(cl["pos_m"]):
            f.write(f"{i + 1} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}\n")
        f.write("\nTypes\n\n" + "".join(f"{i + 1} 1\n" for i in range(cl["atoms"])))
        f.write("\nDiameters\n\n" + "".join(f"{i + 1} {d_m:.12g}\n" for i in range(cl["atoms"])))
        f.write("\nMasses\n\n" + "".join(f"{i + 1} {mm:.12g}\n" for i, mm in enumerate(cl["mass_kg"])))


def granular_coeffs(E_eff, G_eff, mu, tsuji_in, stiffness_scale=1.0):
    kn = 4.0 / 3.0 * E_eff * stiffness_scale
    kt = 8.0 * G_eff * stiffness_scale
    x_gammat = 2.0 * math.sqrt(G_eff / E_eff)
    return (f"hertz {kn:.10g} {tsuji_in:.15g} tangential mindlin {kt:.10g} {x_gammat:.10g} {mu:.10g} "
            f"damping tsuji limit_damping")


CPU_MARK = '''python cpu_mark here """
import resource
def cpu_mark():
    r = resource.getrusage(resource.RUSAGE_SELF)
    with open("cpu_marks.txt", "a") as f:
        f.write("%.6f\\n" % (r.ru_utime + r.ru_stime))
"""'''


def write_lammps_pour(path, m, cl, args, dt_s, total_steps, releases, extra_steps, with_python):
    """releases: [(step, [(centre, quaternion), ...])] from release_schedule. Phase A: total_steps (libct's run);
    phase B (with_python and extra_steps > 0): up to extra_steps more, halted at the first check where the bed is
    settled by libct's criterion; the process's own CPU seconds are appended to cpu_marks.txt at the end of each."""
    r, L = m["r_m"], m["L_m"]
    mu = m["mat"]["mu"]
    skin = r  # libct's default skin d/2
    pair = granular_coeffs(m["E_pp_pa"], m["G_pp_pa"], mu, m["tsuji_in_pp"])
    floor = granular_coeffs(m["E_pw_pa"], m["G_pw_pa"], mu, m["tsuji_in_pw"])
    tube = granular_coeffs(m["E_pw_pa"], m["G_pw_pa"], mu, m["tsuji_in_pw"],
                           stiffness_scale=math.sqrt(1 - r / (2 * TUBE_RADIUS_M)))
    check_steps = max(1, round(CHECK_INTERVAL_S / dt_s))
    box = TUBE_RADIUS_M + 3e-3
    lines = [
        "# LAMMPS side of bench/run_dem_lammps.py: libct's bench_dem pour with hexapod clumps",
        f"# alpha = {L / m['d_m']:.3g}, {args.n} particles, {args.per_release} per {RELEASE_INTERVAL_S} s, "
        f"softening {args.softening:g}, {total_steps} steps of {dt_s:.6g} s",
        "units si",
        "atom_style sphere",
        "atom_modify map array",
        "fix pmol all property/atom mol ghost yes",
        "boundary f f f",
        f"region box block {-box:.6g} {box:.6g} {-box:.6g} {box:.6g} -0.003 {RELEASE_HEIGHT_M + L:.6g}",
        "create_box 1 box",
        "molecule hex hexapod.mol",
        f"comm_modify vel yes cutoff {L + 2 * m['d_m']:.6g}",
        f"neighbor {skin:.6g} bin",
        "neigh_modify delay 0 every 1 check yes exclude molecule/intra all",
        "pair_style granular",
        f"pair_coeff * * {pair}",
        f"fix grav all gravity {G_M_S2} vector 0 0 -1",
        f"timestep {dt_s:.12g}",
        "compute ket all ke/rigid rig",
        "compute ker all erotate/rigid rig",
        "thermo_style custom step time c_ket c_ker",
        "thermo_modify norm no lost error flush no",
        "thermo_modify format float %.10g",
        f"thermo {check_steps}",
    ]
    seed_lmp = 12345
    positions = []
    for i, (step, batch) in enumerate(releases):
        end = releases[i + 1][0] if i + 1 < len(releases) else total_steps
        if i > 0:
            lines += ["unfix rig", "unfix tube", "unfix floor"]
        for x, q in batch:
            ang, ax = axis_angle_deg(q)
            lines.append(f"create_atoms 0 single {x[0]:.12g} {x[1]:.12g} {x[2]:.12g} mol hex {seed_lmp} "
                         f"rotate {ang:.12g} {ax[0]:.12g} {ax[1]:.12g} {ax[2]:.12g} units box")
            positions.append((step, x, q))
        lines += [f"fix floor all wall/gran granular {floor} zplane 0.0 NULL",
                  f"fix tube all wall/gran granular {tube} zcylinder {TUBE_RADIUS_M:.12g}",
                  "fix rig all rigid/nve/small molecule",
                  f"run {end - step} post no"]
    n_bodies = len(positions)
    if with_python:
        lines += [CPU_MARK, "python cpu_mark invoke"]
        if extra_steps > 0:
            earliest = releases[-1][0] * dt_s + m["fall_time_s"]
            lines += [f"variable settled equal \"time >= {earliest - 1e-9:.12g} && "
                      f"(c_ket + c_ker) / {n_bodies} < {m['settle_ke_j']:.12g}\"",
                      f"fix halt all halt {check_steps} v_settled > 0.5 error continue",
                      f"run {extra_steps} post no",
                      "python cpu_mark invoke"]
    lines.append("write_dump all custom final.dump id mol x y z modify sort id")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return dict(check_steps=check_steps, skin_m=skin, inserted=n_bodies)


def parse_lammps_thermo(log_text):
    rows = []
    for line in log_text.splitlines():
        p = line.split()
        if len(p) == 4 and p[0].isdigit():
            try:
                rows.append((int(p[0]), float(p[1]), float(p[2]) + float(p[3])))
            except ValueError:
                pass
    return rows


# ----------------------------------------------------------------------------------------------------------------
# The single collision

def lammps_collision(lmp, workdir, dt_over_tc, damping, tag):
    """Two 9.5 mm acrylic spheres head-on at 1 m/s (bench_dem sweep's case); damping 'matched', 'tsuji0.6', 'none'.
    Returns (restitution, peak overlap / Hertz)."""
    mat = ACRYLIC
    r = 4.75e-3
    mass = mat["rho_kg_m3"] * 4.0 / 3.0 * math.pi * r ** 3
    E_eff, G_eff = e_star_pa(mat, mat), g_star_pa(mat, mat)
    t_c = hertz_collision_time_s(E_eff, 0.5 * r, 0.5 * mass, 1.0)
    dt = dt_over_tc * t_c
    kn, kt = 4.0 / 3.0 * E_eff, 8.0 * G_eff
    x_gammat = 2.0 * math.sqrt(G_eff / E_eff)
    if damping == "none":
        law = f"hertz {kn:.10g} 0.0 tangential mindlin {kt:.10g} 0.0 {mat['mu']} damping velocity"
    else:
        e_in = tsuji_input_for(damping_c_for_restitution(RESTITUTION)) if damping == "matched" else RESTITUTION
        law = (f"hertz {kn:.10g} {e_in:.15g} tangential mindlin {kt:.10g} {x_gammat:.10g} {mat['mu']} "
               f"damping tsuji limit_damping")
    steps = math.ceil((2e-7 + 1.5 * t_c) / dt) + 10
    src = "\n".join([
        "units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
        "region box block -0.05 0.05 -0.05 0.05 -0.05 0.05", "create_box 1 box",
        f"create_atoms 1 single {-r - 1e-7:.15g} 0 0", f"create_atoms 1 single {r + 1e-7:.15g} 0 0",
        f"set atom * diameter {2 * r:.15g} density {mat['rho_kg_m3']}",
        "set atom 1 vx 0.5", "set atom 2 vx -0.5",
        "comm_modify vel yes", "neighbor 0.001 bin", "neigh_modify delay 0 every 1 check yes",
        "pair_style granular", f"pair_coeff * * {law}", "fix 1 all nve/sphere", f"timestep {dt:.15g}",
        "variable gap equal x[2]-x[1]", "variable dv equal vx[2]-vx[1]",
        "thermo_style custom step v_gap v_dv", "thermo_modify format float %.17g", "thermo 1",
        f"run {steps}"]) + "\n"
    inp = os.path.join(workdir, f"collision_{tag}.in")
    with open(inp, "w") as f:
        f.write(src)
    p = subprocess.run([lmp, "-in", inp, "-log", "none", "-echo", "none"], cwd=workdir, stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    if p.returncode != 0:
        raise RuntimeError(f"LAMMPS collision run failed:\n{p.stdout[-2000:]}")
    max_ov, touched, e = 0.0, False, None
    for line in p.stdout.splitlines():
        q = line.split()
        if len(q) != 3 or not q[0].isdigit():
            continue
        ov = 2 * r - float(q[1])
        max_ov = max(max_ov, ov)
        touched = touched or ov > 0
        if touched and ov < -1e-7:
            e = float(q[2])
            break
    if e is None:
        raise RuntimeError("LAMMPS collision: the spheres did not separate")
    return e, max_ov / hertz_peak_overlap_m(E_eff, 0.5 * r, 0.5 * mass, 1.0)


def libct_sweep(bench_dem):
    p = subprocess.run([bench_dem, "sweep"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
    if p.returncode != 0:
        raise RuntimeError(f"bench_dem sweep failed: {p.stderr[-2000:]}")
    rows = [json.loads(l) for l in p.stdout.splitlines() if l.startswith("{")]
    return [r for r in rows if r["bench"] == "collision_dt"]


# ----------------------------------------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--L-mm", type=float, default=30.0, help="hexapod tip-to-tip span (d = 3 mm); default 30 (alpha 10)")
    ap.add_argument("--n", type=int, default=40, help="particles (default 40)")
    ap.add_argument("--per-release", type=int, default=5, help="particles per release (default 5)")
    ap.add_argument("--softening", type=float, default=1.0, help="modulus softening s, E = s E_real (default 1)")
    ap.add_argument("--max-time-s", type=float, default=2.0,
                    help="max simulated time, libct's pour and LAMMPS's phase B (default 2)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=3, help="libct/LAMMPS pairs of runs, interleaved (default 3)")
    ap.add_argument("--spacing-d", type=float, default=0.5, help="largest arm-sphere spacing in d (default 0.5)")
    ap.add_argument("--rayleigh-fraction", type=float, default=0.2, help="dt <= this x T_R, both codes (0.2)")
    ap.add_argument("--steps-per-collision", type=float, default=50, help="dt <= t_c / this, both codes (50)")
    ap.add_argument("--paper", action="store_true", help="the paper's pour: alpha 10, 250 particles, 5 per release, "
                    "max 30 s (overrides --L-mm, --n, --per-release, --max-time-s)")
    ap.add_argument("--min-ratio", type=float, default=None,
                    help="exit 1 when LAMMPS/libct CPU s per simulated s is below this")
    ap.add_argument("--install", action="store_true", help="apt-get install lammps when lmp is missing")
    ap.add_argument("--workdir", default=None, help="keep the LAMMPS inputs, logs and dumps here")
    ap.add_argument("--bench-dem", default=os.path.join(REPO, "build", "bench", "bench_dem"))
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    if args.paper:
        args.L_mm, args.n, args.per_release, args.max_time_s = 30.0, 250, 5, 30.0
    if args.L_mm <= 3.0:
        raise SystemExit("only hexapods (L > d = 3 mm) are compared")

    lmp, lmp_version, lmp_python = ensure_lammps(args.install)
    if not os.access(args.bench_dem, os.X_OK):
        print(f"FAIL: {args.bench_dem} not built (./setup.sh build, or cmake -S . -B build -DCT_BUILD_BENCH=ON && "
              f"cmake --build build --target bench_dem)")
        sys.exit(1)
    workdir = args.workdir or tempfile.mkdtemp(prefix="dem_lammps_")
    os.makedirs(workdir, exist_ok=True)

    m = model(args)
    cl = clump(m["d_m"], m["L_m"], args.spacing_d, m["mass_kg"], m["inertia_kg_m2"])
    write_molecule(os.path.join(workdir, "hexapod.mol"), cl, m["d_m"])
    dt_s = m["dt_rule"](args.rayleigh_fraction, args.steps_per_collision)
    dt_limit = "rayleigh" if args.rayleigh_fraction * m["T_R_s"] <= m["t_c_s"] / args.steps_per_collision else "collision"
    alpha = m["L_m"] / m["d_m"]
    print(f"LAMMPS {lmp_version} ({lmp}); libct {args.bench_dem}; work dir {workdir}")
    print(f"pour: alpha {alpha:.3g} (d 3 mm, L {args.L_mm:g} mm), {args.n} particles, {args.per_release} per "
          f"{RELEASE_INTERVAL_S} s from {RELEASE_HEIGHT_M} m, tube R {TUBE_RADIUS_M * 1e3:g} mm, softening "
          f"{args.softening:g}, seed {args.seed}")
    print(f"hexapod: V {m['volume_m3'] * 1e9:.3f} mm^3, M {m['mass_kg'] * 1e3:.5g} g, I {m['inertia_kg_m2']:.5g} kg m^2"
          f" (libct); clump: {cl['atoms']} spheres of d, {cl['per_half_arm']} per half arm at "
          f"{cl['spacing_m'] * 1e3:.4g} mm = {cl['spacing_m'] / m['d_m']:.3f} d, masses "
          f"{cl['mass_kg'].min() * 1e6:.4g}..{cl['mass_kg'].max() * 1e6:.4g} mg (sum = M, inertia = I; uniform masses "
          f"would give I x {cl['inertia_uniform_kg_m2'] / m['inertia_kg_m2']:.3f}); a full clump axis holds "
          f"{cl['line_volume_m3'] / (math.pi * m['r_m'] ** 2 * (m['L_m'] - m['d_m']) + 4 / 3 * math.pi * m['r_m'] ** 3):.3f}"
          f" of the capsule's volume, grooves {cl['groove_depth_m'] / m['d_m']:.3f} d deep")
    print(f"law: E* {m['E_pp_pa']:.4g} Pa, G* {m['G_pp_pa']:.4g} Pa (wall {m['E_pw_pa']:.4g}, {m['G_pw_pa']:.4g}); "
          f"libct zeta {m['c_pp'] / (2 * math.sqrt(1.5)):.6f} -> tsuji c {m['c_pp']:.6f} = LAMMPS input "
          f"{m['tsuji_in_pp']:.6f} (its polynomial at 0.6 gives c {tsuji_polynomial(0.6):.6f})")
    print(f"time step (both): T_R {m['T_R_s']:.4g} s, t_c(v_max {m['v_max_m_s']:.3g} m/s) {m['t_c_s']:.4g} s, "
          f"dt {dt_s:.5g} s = {dt_s / m['T_R_s']:.4f} T_R = {dt_s / m['t_c_s']:.4f} t_c ({dt_limit})", flush=True)

    libct_runs, lammps_runs = [], []
    lmp_input = None
    failed = []
    for rnd in range(args.rounds):
        cmd = [args.bench_dem, "pour", f"{args.L_mm:g}", str(args.n), str(args.per_release), f"{args.softening:g}",
               "1", f"{args.max_time_s:g}", str(args.seed), "0", f"{args.steps_per_collision:g}",
               f"{args.rayleigh_fraction:g}"]
        print(f"[round {rnd + 1}] libct: {' '.join(cmd)}", flush=True)
        p, cpu, wall = run_child(cmd, log_path=os.path.join(workdir, f"libct_{rnd + 1}.log"))
        js = [json.loads(l) for l in p.stdout.splitlines() if l.startswith("{")]
        if p.returncode != 0 or not js:
            failed.append(f"libct round {rnd + 1}: exit {p.returncode}: {p.stderr[-500:]}")
            break
        j = js[-1]
        j.update(child_cpu_s=cpu, child_wall_s=wall)
        libct_runs.append(j)
        print(f"  libct: {j['steps']} steps, {j['sim_time_s']:.3f} s simulated, settled {j['settled']}, "
              f"CPU {cpu:.1f} s (its own clock {j['cpu_s']:.1f} s), wall {wall:.1f} s", flush=True)
        if abs(j["dt_s"] / dt_s - 1) > 2e-3:
            print(f"  WARNING: libct's dt {j['dt_s']:.5g} s differs from this script's {dt_s:.5g} s")
        if lmp_input is None:
            total_steps = int(j["steps"]) if abs(j["dt_s"] / dt_s - 1) <= 2e-3 else round(j["sim_time_s"] / dt_s)
            releases = release_schedule(m, args, dt_s, total_steps, np.random.default_rng(args.seed))
            t_a = total_steps * dt_s
            extra_steps = max(0, math.ceil((args.max_time_s - t_a) / dt_s - 1e-9))
            lmp_input = os.path.join(workdir, "pour.in")
            info = write_lammps_pour(lmp_input, m, cl, args, dt_s, total_steps, releases, extra_steps, lmp_python)
            particle_steps = 0
            n_now = 0
            for i, (s0, batch) in enumerate(releases):
                n_now += len(batch)
                end = releases[i + 1][0] if i + 1 < len(releases) else total_steps
                particle_steps += n_now * (end - s0)
            last_release_s = releases[-1][0] * dt_s
        print(f"[round {rnd + 1}] LAMMPS: {lmp} -in pour.in ({total_steps} steps = libct's run, then up to "
              f"{extra_steps if lmp_python else 0} more until settled; {info['inserted']} bodies in "
              f"{len(releases)} releases)", flush=True)
        marks_path = os.path.join(workdir, "cpu_marks.txt")
        if os.path.exists(marks_path):
            os.remove(marks_path)
        p, cpu, wall = run_child([lmp, "-in", "pour.in", "-log", f"lammps_{rnd + 1}.log", "-screen", "none"],
                                 cwd=workdir)
        log_path = os.path.join(workdir, f"lammps_{rnd + 1}.log")
        log_text = open(log_path).read() if os.path.exists(log_path) else p.stdout + p.stderr
        if p.returncode != 0 or "ERROR" in log_text:
            err = [l for l in log_text.splitlines() if "ERROR" in l]
            failed.append(f"LAMMPS round {rnd + 1}: exit {p.returncode}: {err[-1] if err else p.stderr[-500:]}")
            break
        marks = [float(x) for x in open(marks_path).read().split()] if os.path.exists(marks_path) else []
        loops = [float(x) for x in re.findall(r"Loop time of ([0-9.eE+-]+) on", log_text)]
        wall_a = sum(loops[:len(releases)]) if len(loops) >= len(releases) else wall
        cpu_a = marks[0] if marks else cpu  # the process's own CPU at the end of libct's duration
        rows = parse_lammps_thermo(log_text)
        n_bodies = info["inserted"]
        settled_at = next((t for (_, t, ke) in rows if t >= last_release_s + m["fall_time_s"] - 1e-9
                           and ke / n_bodies < m["settle_ke_j"]), None)
        t_end = rows[-1][1] if rows else t_a
        centres, rots = poses_from_dump(os.path.join(workdir, "final.dump"), cl["pos_m"])
        pf = packing_fraction(centres, rots, m["d_m"], m["L_m"], TUBE_RADIUS_M)
        escaped = int(np.sum((np.hypot(centres[:, 0], centres[:, 1]) > TUBE_RADIUS_M + m["d_m"])
                             | (centres[:, 2] < -m["d_m"])))
        ke_a = next((ke for (st, _, ke) in rows if st == total_steps), float("nan")) / n_bodies
        lr = dict(steps=total_steps, sim_time_s=t_a, n=len(centres), particle_steps=particle_steps,
                  atom_steps=particle_steps * cl["atoms"], cpu_s=cpu_a, child_cpu_s=cpu, child_wall_s=wall,
                  wall_a_s=wall_a,
                  settled_at_s=settled_at, end_time_s=t_end, cpu_to_end_s=marks[-1] if marks else cpu,
                  ke_per_particle_at_libct_end_j=ke_a, ke_per_particle_end_j=rows[-1][2] / n_bodies if rows else None,
                  escaped=escaped, phi_bulk=pf["bulk"], phi_to_top=pf["to_top"], height_mm=pf["height_m"] * 1e3)
        lammps_runs.append(lr)
        print(f"  LAMMPS: CPU {cpu_a:.1f} s over libct's {t_a:.3f} s ({cpu:.1f} s in all, to {t_end:.3f} s), wall "
              f"{wall:.1f} s, settled {'at %.3f s' % settled_at if settled_at is not None else 'no'}, phi bulk "
              f"{pf['bulk']:.4f} to top {pf['to_top']:.4f}", flush=True)

    # single collision, both codes
    coll = {}
    try:
        sweep = libct_sweep(args.bench_dem)
        fr_pour = dt_s / m["t_c_s"]
        fracs = sorted({r["dt_over_t_c"] for r in sweep} | {round(fr_pour, 6)}, reverse=True)
        table = []
        for f in fracs:
            e_l, _ = lammps_collision(lmp, workdir, f, "matched", f"e_{f:g}")
            _, ov_l = lammps_collision(lmp, workdir, f, "none", f"ov_{f:g}")
            lib = next((r for r in sweep if abs(r["dt_over_t_c"] - f) < 1e-9), None)
            table.append(dict(dt_over_t_c=f, libct_e_rel_err=lib["e_rel_err"] if lib else None,
                              libct_overlap_rel_err=lib["undamped_overlap_rel_err"] if lib else None,
                              lammps_e_rel_err=e_l / RESTITUTION - 1, lammps_overlap_rel_err=ov_l - 1))
        e_naive, _ = lammps_collision(lmp, workdir, fr_pour, "tsuji0.6", "naive")
        coll = dict(rows=table, pour_dt_over_t_c=fr_pour, lammps_tsuji_input_0p6_e_rel_err=e_naive / RESTITUTION - 1)
    except Exception as ex:  # noqa: BLE001 - reported as a failure below
        failed.append(f"collision check: {ex}")

    # ------------------------------------------------------------------------------------------------------------
    def med(runs, key):
        vals = [r[key] for r in runs if r.get(key) is not None]
        return float(np.median(vals)) if vals else float("nan")

    out = dict(bench="dem_vs_lammps", lammps_version=lmp_version, load_average=os.getloadavg(), alpha=round(alpha, 3), n=args.n,
               per_release=args.per_release, softening=args.softening, seed=args.seed, rounds=args.rounds,
               dt_s=dt_s, dt_over_T_R=dt_s / m["T_R_s"], dt_over_t_c=dt_s / m["t_c_s"], dt_limited_by=dt_limit,
               clump_atoms=cl["atoms"], clump_spacing_d=cl["spacing_m"] / m["d_m"],
               lammps_tsuji_input=m["tsuji_in_pp"], failed=failed)
    if libct_runs and lammps_runs:
        l0, m0 = libct_runs[0], lammps_runs[0]
        lc = dict(sim_time_s=l0["sim_time_s"], steps=l0["steps"], n=l0["n"], dt_s=l0["dt_s"],
                  particle_steps=l0["particle_steps"], cpu_s=med(libct_runs, "child_cpu_s"),
                  wall_s=med(libct_runs, "child_wall_s"), own_clock_cpu_s=med(libct_runs, "cpu_s"),
                  settled=l0["settled"], settled_at_s=l0["sim_time_s"] if l0["settled"] else None,
                  cpu_to_settled_s=med(libct_runs, "child_cpu_s") if l0["settled"] else None,
                  phi_bulk=l0["phi_bulk"], phi_to_top=l0["phi_to_top"], height_mm=l0["height_mm"],
                  max_overlap_over_d=l0["max_overlap_over_d"], escaped=l0["escaped"],
                  ke_per_particle_end_j=l0["ke_per_particle_j"])
        la = dict(sim_time_s=m0["sim_time_s"], steps=m0["steps"], n=m0["n"], dt_s=dt_s,
                  particle_steps=m0["particle_steps"], cpu_s=med(lammps_runs, "cpu_s"),
                  wall_s=med(lammps_runs, "wall_a_s"), whole_run_cpu_s=med(lammps_runs, "child_cpu_s"),
                  whole_run_wall_s=med(lammps_runs, "child_wall_s"), end_time_s=m0["end_time_s"],
                  settled=m0["settled_at_s"] is not None, settled_at_s=m0["settled_at_s"],
                  cpu_to_settled_s=med(lammps_runs, "cpu_to_end_s") if m0["settled_at_s"] is not None else None,
                  phi_bulk=m0["phi_bulk"], phi_to_top=m0["phi_to_top"], height_mm=m0["height_mm"],
                  escaped=m0["escaped"], ke_per_particle_at_libct_end_j=m0["ke_per_particle_at_libct_end_j"],
                  ke_per_particle_end_j=m0["ke_per_particle_end_j"])
        for side in (lc, la):
            side["particle_steps_per_cpu_s"] = side["particle_steps"] / side["cpu_s"]
            side["cpu_s_per_sim_s"] = side["cpu_s"] / side["sim_time_s"]
        ratio = la["cpu_s_per_sim_s"] / lc["cpu_s_per_sim_s"]
        out.update(libct=lc, lammps=la, libct_advantage_cpu_per_sim_s=ratio,
                   libct_advantage_particle_steps_per_cpu_s=lc["particle_steps_per_cpu_s"] / la["particle_steps_per_cpu_s"],
                   libct_cpu_s_rounds=[r["child_cpu_s"] for r in libct_runs],
                   lammps_cpu_s_rounds=[r["cpu_s"] for r in lammps_runs])

        def row(name, a, b, fmt=str):
            cell = lambda x: "—" if x is None else fmt(x)
            print(f"| {name} | {cell(a)} | {cell(b)} |")
        f2, f3, f4 = (lambda x: "%.2f" % x), (lambda x: "%.3f" % x), (lambda x: "%.4f" % x)
        print()
        print(f"| {args.n} hexapods, alpha {alpha:.3g}, softening {args.softening:g}, seed {args.seed} "
              f"| libct (capsules) | LAMMPS (clumps) |")
        print("|---|---|---|")
        row("particles (bodies' primitives)", f"{lc['n']} (3 capsules)", f"{la['n']} ({cl['atoms']} spheres)")
        row("dt (s)", lc["dt_s"], la["dt_s"], lambda x: "%.4g" % x)
        row("simulated s (libct's pour; LAMMPS the same)", lc["sim_time_s"], la["sim_time_s"], f3)
        row("steps", lc["steps"], la["steps"])
        row(f"CPU s (median of {args.rounds})", lc["cpu_s"], la["cpu_s"], f2)
        row("wall s (libct: process; LAMMPS: run loops)", lc["wall_s"], la["wall_s"], f2)
        row("particle-steps / CPU-s", lc["particle_steps_per_cpu_s"], la["particle_steps_per_cpu_s"],
            lambda x: "%.3e" % x)
        row("**CPU s / simulated s**", lc["cpu_s_per_sim_s"], la["cpu_s_per_sim_s"], f2)
        row("KE per particle at libct's end (J; settled < %.3g)" % m["settle_ke_j"], lc["ke_per_particle_end_j"],
            la["ke_per_particle_at_libct_end_j"], lambda x: "%.3g" % x)
        row(f"settled bed at (s; max {args.max_time_s:g})", lc["settled_at_s"], la["settled_at_s"], f3)
        row("CPU s to the settled bed", lc["cpu_to_settled_s"], la["cpu_to_settled_s"], f2)
        row("phi bulk (final bed)", lc["phi_bulk"], la["phi_bulk"], f4)
        row("phi to top (final bed)", lc["phi_to_top"], la["phi_to_top"], f4)
        row("bed height H (mm)", lc["height_mm"], la["height_mm"], lambda x: "%.1f" % x)
        row("escaped", lc["escaped"], la["escaped"])
        print(f"\nlibct's advantage in CPU s per simulated s: x{ratio:.2f} (LAMMPS / libct, the same simulated "
              f"time, the same dt; target x5)")
    if coll:
        out["collision"] = coll
        print(f"\nsingle collision (9.5 mm acrylic spheres, 1 m/s, e 0.6; pour step at dt/t_c = "
              f"{coll['pour_dt_over_t_c']:.4f}):")
        print("| dt / t_c | libct e error | LAMMPS e error | libct overlap error | LAMMPS overlap error |")
        print("|---|---|---|---|---|")
        pct = lambda x: "—" if x is None else "%+.3f %%" % (100 * x)
        for r in coll["rows"]:
            print(f"| {r['dt_over_t_c']:.4g} | {pct(r['libct_e_rel_err'])} | {pct(r['lammps_e_rel_err'])} | "
                  f"{pct(r['libct_overlap_rel_err'])} | {pct(r['lammps_overlap_rel_err'])} |")
        print(f"LAMMPS with the tsuji input 0.6 (its polynomial) at the pour's dt/t_c: e error "
              f"{pct(coll['lammps_tsuji_input_0p6_e_rel_err'])}")
    print(json.dumps(out, separators=(",", ":"), default=float))
    if args.workdir is None and not failed:
        shutil.rmtree(workdir, ignore_errors=True)
    if failed:
        for f in failed:
            print("FAIL:", f)
        sys.exit(1)
    if args.min_ratio is not None and not (out.get("libct_advantage_cpu_per_sim_s", 0) >= args.min_ratio):  # NaN fails
        print(f"FAIL: libct's advantage x{out.get('libct_advantage_cpu_per_sim_s', 0):.2f} < --min-ratio {args.min_ratio}")
        sys.exit(1)


if __name__ == "__main__":
    main()
