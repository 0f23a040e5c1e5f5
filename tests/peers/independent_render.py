#!/usr/bin/python3
"""An independent CT-like renderer of granular packings (spheres, hexapods) in a tube on a floor, with ground truth.

Written from the scene format alone (libct/include/ct/synth/scene.hpp, ct/io/raw_json.hpp), sharing no code and no
method with libct's renderer, so that `ct analyze` + `ct score` can be checked against volumes it did not make.
numpy + scipy (+ scikit-image for --fbp) only.

    python3 tests/peers/independent_render.py --out DIR [options]

writes DIR/volume.raw (uint16 little-endian, (nz, ny, nx), x fastest), DIR/volume.raw.json (sidecar) and
DIR/scene.json (ct-scene version 1: volume, shapes (one per distinct size), particles, tubes, floor, meta with every
render parameter, the packing's own gap list and the measured CNR). `ct score DIR/scene.json ANALYSIS_DIR` computes the
truth from that geometry.

Geometry (internally in voxel units, lab frame: tube axis x = y = 0, floor top z = 0, gravity −z)
  --kind spheres|hexapods   spheres of diameter d; hexapods = three orthogonal sphero-cylinders of diameter d and
                            tip-to-tip span L = alpha·d sharing a centre (arm a along (−1)^a column a//2 of R)
  --n N (30)  --d-mm (3.0)  --voxel-mm (0.25, so d = 12 voxels)  --alpha (3.3)  --seed (1)
  --d-spread s (0)          each particle's d uniform in d·[1−s, 1+s] (hexapods keep alpha); one shape per particle
  --tube-inner-mm (spheres 2.2·d·(1+s), hexapods 1.25·L)  --wall-mm (max(0.35 d, 3 voxels))
  --floor-mm (max(0.5 d, 5 voxels): slab thickness under z = 0)   --no-tube  --no-floor
                            (without them the packing is still confined by the same, now invisible, cylinder and plane;
                            the scene then has no tube / floor and the truth has no wall / floor contacts)
Packing (contacts are exact: a touching pair is left at gap −1e-6 voxel, so that gap ≤ 0 survives rounding)
  spheres:  sequential deposition: each sphere is dropped at a random (x, y) (a fraction --wall-fraction (0.3) of them
            against the wall), falls to its first contact (analytic), then rolls quasi-statically without friction:
            the support forces are the non-negative least-squares balance of gravity on the touching normals
            (scipy nnls), the sphere moves along the unbalanced force while staying on the supporting surfaces (Newton
            projection), each new contact is found by bisection, contacts that pull are released, until gravity is
            balanced (typically 3 contacts, or the floor). Exact zero gaps to spheres, wall and floor.
  hexapods: random orientation (uniform quaternion), random (x, y) inside the tube (--wall-fraction of them pushed
            out along a random azimuth until the solid touches the wall, by bisection), then lowered to the first
            contact with the floor or a placed particle: conservative advancement on the exact capsule–capsule distance
            (segment–segment closest points), then bisection on z to 1e-12 voxel. --drop-trials k (24) such drops
            per particle, the lowest resting one kept (greedy densification; one contact below each particle).
  --gap-fraction g (0.15)   that fraction of particles settles with its size inflated by a gap drawn uniformly in
            [--gap-min-vox 0.25, --gap-max-vox 3] voxels against particles and the floor: they rest at that exact gap
            from their supports (known near pairs). Every pair's gap is recomputed independently at the end
            (meta.gap_check) and listed (meta.pairs: gaps < 3 voxels).
Grey levels and partial volume
  --air (24000) --particle (34000) --container-fraction f (1.0): container grey = air + f·(particle − air)
  Each voxel's grey is air + contrast·(particle fraction + f·container fraction), the fractions its exact volume
  covered by the solids: voxels farther than √3/2 from a surface (1-Lipschitz signed distance) are 0 or 1; the others
  are split into --pv-sub³ (4³) sub-cubes, and each sub-cube's covered fraction is the exact volume of the cube under the
  tangent plane of the signed distance at its centre (the CDF of a sum of three uniforms: a piecewise cubic), so only
  the surface's curvature across a quarter voxel is approximated: against 24³-point brute-force sampling a hexapod's
  surface voxels are off by 3e-4 of the contrast on the mean, 0.4 % at the 99th percentile, < 1 % at most (--selftest). The tube's
  annulus and the floor's disc are done the same way in 2-D (4² sub-squares, exact line–square areas); the slab's z
  extent exactly.
Blur (applied to the ideal image)
  --psf gaussian|lorentzian|box|twogauss  --psf-sigma-vox σ (1.0); every kernel has per-axis second moment σ²:
    gaussian   sampled Gaussian, its width set so the discrete kernel's variance is σ² exactly (separable)
    box        separable cube: each 1-D kernel is a box of width a averaged over the voxel, a chosen so its variance = σ²
    twogauss   0.8·G(σ1) + 0.2·G(3σ1), σ1 = σ/√2.6 (a core with a halo)
    lorentzian isotropic (1 + r²/γ²)^−2 truncated at r = 4σ (sampled, FFT convolution), γ set by bisection so the
               truncated kernel's per-axis second moment is σ² (γ ≈ 0.6σ: a sharp core, power-law tails)
Artefacts (added to the blurred, noiseless image; amplitudes in fractions of the contrast)
  --cupping A   −A·contrast·(1 − (ρ/R)²) for ρ < R (R the tube's outer radius), 0 beyond
  --drift A     A·contrast·(z/(nz−1) − 1/2): a slow linear background gradient along z
  --rings A     concentric rings about the tube axis: each 1-voxel radial band gets A·contrast·N(0, 1)
Noise
  --cnr C (10)  Gaussian noise with σ_air = contrast / C;  --noise-corr-vox c (0): white when 0, else white noise
                filtered by a Gaussian of σ c and rescaled to unit standard deviation;  --poisson: the standard
                deviation scales as √(grey/air) (level-dependent, photon-like); --cnr 0 or inf: no noise
  --fbp VIEWS --dose N0   instead of image-domain noise: per z slice an attenuation map ∝ (grey − air) (scaled so the
                largest line integral is --p-max 2.0), parallel-beam projections (skimage radon, VIEWS angles in [0, 180)),
                Poisson counts I = Poisson(N0·g·exp(−p')) with detector gains g = 1 + --gain-sd·N(0, 1) per (slice,
                detector) (rings), beam hardening p' = p − b·p² (--beam-hardening b), flat field by the nominal N0,
                −log, filtered back-projection (skimage iradon, ramp filter), mapped back with the same air / particle
                levels; the image-domain artefacts are still added if asked. Cost (radon + iradon, one core): measured
                0.06 s per slice at 104² and 360 views (142 slices: 9 s), growing as n²·views — a 160³ volume at 360
                views is ~25 s; the sinograms are held in memory (nz·n·views float32). Keep such volumes ≤ 160³.
Output
  --measure     also print JSON: measured CNR = (mean of particle interiors − mean of air far (≥ 3 + 3σ voxels) from
                every solid) / std of that air; interiors = voxels at least min(r − 1, 1 + 2.5σ) inside a particle.
                The same figures are always in scene.json's meta.measured.
  --selftest    (no --out) checks against brute force and closed forms, ~3 s: segment distances, per-voxel partial
                volume of a hexapod vs 16³ sampling, disc areas, one sphere's mean grey over its box for every PSF
                (air + contrast·V/V_box), each PSF's second moment, and packings (no overlap; contacts at −1e-6 voxel,
                re-measured on densely sampled centrelines). Exit 0 when all pass.

Importable: render(args_namespace) -> dict (see main); parse_args(list) gives the namespace.
"""
import argparse
import json
import math
import os
import sys
import time

try:
    import numpy as np
except ImportError:  # a python3 without numpy on PATH (e.g. pyenv): the system one has Debian's numpy/scipy
    if os.path.exists("/usr/bin/python3") and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    raise
from scipy import ndimage
from scipy.optimize import nnls

EPS = 1e-6          # contact overlap (voxels): touching pairs sit at gap −EPS
EZ = np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------------------------------------------------------
# geometry: segments, capsules
def seg_seg_distance(p0, p1, q0, q1):
    """Closest distance between segments [p0,p1] and [q0,q1] (arrays (..., 3), broadcast). Degenerate ok."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    tiny = 1e-18
    a_s = np.where(a > tiny, a, 1.0)
    e_s = np.where(e > tiny, e, 1.0)
    denom = a * e - b * b
    good = denom > 1e-14 * np.maximum(a * e, tiny)
    s = np.where(good, np.clip((b * f - c * e) / np.where(good, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_s
    s = np.where(t < 0, np.clip(-c / a_s, 0, 1), np.where(t > 1, np.clip((b - c) / a_s, 0, 1), s))
    t = np.clip(t, 0.0, 1.0)
    pdeg = a <= tiny
    qdeg = e <= tiny
    s = np.where(pdeg, 0.0, s)
    t = np.where(pdeg, np.clip(f / e_s, 0, 1), t)
    s = np.where(qdeg & ~pdeg, np.clip(-c / a_s, 0, 1), s)
    t = np.where(qdeg, 0.0, t)
    cp = p0 + d1 * s[..., None]
    cq = q0 + d2 * t[..., None]
    return np.linalg.norm(cp - cq, axis=-1)


def point_segments_sd(pts, segs, r):
    """Signed distance of points (m, 3) to the union of capsules (segments (k, 2, 3), radius r) and its gradient."""
    best = None
    grad = None
    for a, b in segs:
        d = b - a
        dd = float(d @ d)
        if dd > 0:
            t = np.clip(((pts - a) @ d) / dd, 0.0, 1.0)
            cpt = a + t[:, None] * d
        else:
            cpt = a[None, :]
        v = pts - cpt
        dist = np.sqrt(np.einsum("ij,ij->i", v, v))
        if best is None:
            best, grad = dist, v
        else:
            m = dist < best
            best = np.where(m, dist, best)
            grad = np.where(m[:, None], v, grad)
    n = grad / np.maximum(best, 1e-12)[:, None]
    return best - r, n


def random_rotation(rng):
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    u, _, vt = np.linalg.svd(R)
    R = u @ vt
    if np.linalg.det(R) < 0:
        R = -R
    return R


class Particle:
    def __init__(self, centre, R, d, L, kind):
        self.c = np.asarray(centre, float)
        self.R = np.asarray(R, float)
        self.d = float(d)
        self.L = float(L)
        self.r = 0.5 * d
        self.kind = kind
        h = 0.5 * (L - d) if kind == "hexapod" else 0.0
        self.offsets = np.array([[-h * self.R[:, m], h * self.R[:, m]] for m in range(3)]) if h > 0 \
            else np.zeros((1, 2, 3))

    def segs(self, c=None):
        return (self.c if c is None else c) + self.offsets

    def endpoints_off(self):
        return self.offsets.reshape(-1, 3)


def pair_gap(pa, pb, ca=None, cb=None):
    sa = pa.segs(ca)
    sb = pb.segs(cb)
    d = seg_seg_distance(sa[:, None, 0], sa[:, None, 1], sb[None, :, 0], sb[None, :, 1])
    return float(d.min()) - pa.r - pb.r


def wall_gap(p, Rt, c=None):
    c = p.c if c is None else c
    e = c + p.endpoints_off()
    return Rt - float(np.max(np.hypot(e[:, 0], e[:, 1]))) - p.r


def floor_gap(p, c=None):
    c = p.c if c is None else c
    return float(np.min(c[2] + p.endpoints_off()[:, 2])) - p.r


# ------------------------------------------------------------------------------------------------------------------
# packing: spheres (deposition + frictionless quasi-static rolling)
def settle_sphere(xy, r, infl, C, Rr, Rt, z_start, max_steps=3000):
    """C (m,3) centres, Rr (m,) radii of placed spheres. Returns the resting centre."""
    m = len(Rr)

    def gaps(p):
        g = []
        if m:
            g = list(np.linalg.norm(C - p, axis=1) - Rr - r - infl)
        g.append(p[2] - r - infl)                 # floor (index m)
        g.append(Rt - r - math.hypot(p[0], p[1]))  # wall (index m+1)
        return np.array(g)

    def normal(i, p):
        if i < m:
            v = p - C[i]
            return v / np.linalg.norm(v)
        if i == m:
            return EZ.copy()
        v = np.array([-p[0], -p[1], 0.0])
        return v / np.linalg.norm(v)

    def project(p, act):
        p = p.copy()
        for _ in range(60):
            g = gaps(p)[act] + EPS
            if np.max(np.abs(g)) < 1e-13:
                break
            J = np.array([normal(i, p) for i in act])
            p = p - J.T @ np.linalg.lstsq(J @ J.T, g, rcond=None)[0]
        return p

    def fall(p):
        hits = [(p[2] - (r + infl - EPS), m)]  # drop distance to the floor
        if m:
            rho2 = (C[:, 0] - p[0]) ** 2 + (C[:, 1] - p[1]) ** 2
            D = Rr + r + infl - EPS
            ok = rho2 < D * D
            zh = C[ok, 2] + np.sqrt(D[ok] ** 2 - rho2[ok])
            idx = np.nonzero(ok)[0]
            for z, j in zip(zh, idx):
                if z < p[2] - 1e-7:
                    hits.append((p[2] - z, j))
        drop, j = min(hits)
        q = p.copy()
        q[2] -= drop
        return q

    p = np.array([xy[0], xy[1], z_start], float)
    p = fall(p)
    h = 0.25
    prev = None
    for _ in range(max_steps):
        g = gaps(p)
        act = list(np.nonzero(g <= -EPS + 1e-9)[0])
        if not act:
            p = fall(p)
            prev = None
            continue
        N = np.array([normal(i, p) for i in act]).T
        lam, _ = nnls(N, EZ)
        F = N @ lam - EZ
        nf = np.linalg.norm(F)
        if nf < 1e-10:
            break
        keep = [i for i, l in zip(act, lam) if l > 1e-12]
        if not keep:
            p = fall(p)
            prev = None
            continue
        dirn = F / nf
        if prev is not None and dirn @ prev < 0:
            h *= 0.5
        if h < 1e-7:
            break
        prev = dirn
        others = [i for i in range(m + 2) if i not in keep]

        def pt(t):
            return project(p + t * h * dirn, keep)

        q = pt(1.0)
        go = gaps(q)[others] + EPS
        if go.size and go.min() < -1e-10:
            lo, hi = 0.0, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if (gaps(pt(mid))[others] + EPS).min() < -1e-10:
                    hi = mid
                else:
                    lo = mid
            q = pt(hi)
            new = others[int(np.argmin(gaps(q)[others]))]
            q = project(q, keep + [new])
        p = q
    return p


def pack_spheres(rng, n, d_list, Rt, wall_fraction, gap_fraction, gmin, gmax):
    C = np.zeros((0, 3))
    Rr = np.zeros(0)
    infl_list = []
    for i in range(n):
        r = 0.5 * d_list[i]
        infl = rng.uniform(gmin, gmax) if rng.random() < gap_fraction else 0.0
        if rng.random() < wall_fraction:
            rho = Rt - r + EPS
        else:
            rho = (Rt - r) * math.sqrt(rng.random())
        phi = rng.uniform(0, 2 * math.pi)
        xy = (rho * math.cos(phi), rho * math.sin(phi))
        ztop = (C[:, 2] + Rr).max() if len(Rr) else 0.0
        p = settle_sphere(xy, r, infl, C, Rr, Rt, ztop + r + infl + 2.0)
        C = np.vstack([C, p])
        Rr = np.append(Rr, r)
        infl_list.append(infl)
    return C, Rr, infl_list


# ------------------------------------------------------------------------------------------------------------------
# packing: hexapods (random orientation, lowered to the first contact)
def lower_hexapod(P, xy, infl, placed):
    """Lowers particle P (orientation set) at horizontal position xy to its first contact (floor or placed); returns
    the centre z. Conservative advancement on the exact capsule distance, then bisection."""
    off = P.endpoints_off()
    lowest = float(off[:, 2].min())
    z_floor_stop = P.r + infl - EPS - lowest   # centre z where the floor gap = infl − EPS
    tops = [q.c[2] + float(q.endpoints_off()[:, 2].max()) + q.r for q in placed]
    z = max(z_floor_stop, (max(tops) if tops else 0.0) - lowest + P.r + infl + 1.0)
    cand = [q for q in placed
            if math.hypot(q.c[0] - xy[0], q.c[1] - xy[1]) < 0.5 * (q.L + P.L) + infl + 1.0]
    if cand:
        QS = np.array([q.segs() for q in cand])          # (k, 3, 2, 3)
        QR = np.array([q.r for q in cand])

    def gp(zc):
        if not cand:
            return math.inf
        c = np.array([xy[0], xy[1], zc])
        s = P.segs(c)                                    # (3, 2, 3)
        dd = seg_seg_distance(s[None, :, None, 0], s[None, :, None, 1],
                              QS[:, None, :, 0], QS[:, None, :, 1])  # (k, 3, 3)
        return float((dd.reshape(len(cand), -1).min(axis=1) - QR).min()) - P.r - infl + EPS

    while True:
        g = gp(z)
        if g < 0:
            raise RuntimeError("hexapod placement started in overlap")
        zn = z - max(g, 0.02)
        at_floor = zn <= z_floor_stop
        if at_floor:
            zn = z_floor_stop
        if gp(zn) < 0:
            lo, hi = zn, z           # gp(lo) < 0 <= gp(hi)
            for _ in range(100):
                mid = 0.5 * (lo + hi)
                if gp(mid) < 0:
                    lo = mid
                else:
                    hi = mid
                if hi - lo < 1e-12:
                    break
            return hi
        z = zn
        if at_floor:
            return z


def pack_hexapods(rng, n, d_list, alpha, Rt, wall_fraction, gap_fraction, gmin, gmax, trials):
    """Each particle: `trials` random (orientation, x, y) drops, each lowered to its first contact; the lowest
    resting centre is kept (a greedy densification; contacts stay exact)."""
    placed = []
    infl_list = []
    for i in range(n):
        d = d_list[i]
        infl = rng.uniform(gmin, gmax) if rng.random() < gap_fraction else 0.0
        best = None
        for trial in range(trials):
            for attempt in range(200):
                P = Particle([0, 0, 0], random_rotation(rng), d, alpha * d, "hexapod")
                if wall_gap(P, Rt, np.zeros(3)) > 0:
                    break
            else:
                raise RuntimeError("tube too narrow for the hexapod: raise --tube-inner-mm")
            phi = rng.uniform(0, 2 * math.pi)
            u = np.array([math.cos(phi), math.sin(phi), 0.0])
            if rng.random() < wall_fraction:   # push out until the solid touches the wall (gap −EPS)
                lo, hi = 0.0, Rt
                for _ in range(80):
                    mid = 0.5 * (lo + hi)
                    if wall_gap(P, Rt, mid * u) + EPS > 0:
                        lo = mid
                    else:
                        hi = mid
                xy = hi * u
            else:
                for _ in range(1000):
                    rho = Rt * math.sqrt(rng.random())
                    xy = rho * u
                    if wall_gap(P, Rt, xy) > 0:
                        break
                    phi = rng.uniform(0, 2 * math.pi)
                    u = np.array([math.cos(phi), math.sin(phi), 0.0])
            z = lower_hexapod(P, xy, infl, placed)
            if best is None or z < best[0]:
                best = (z, P, xy)
        z, P, xy = best
        P.c = np.array([xy[0], xy[1], z])
        placed.append(P)
        infl_list.append(infl)
    return placed, infl_list


def all_gaps(parts, Rt, with_wall=True, with_floor=True, limit=3.0):
    """Independent gap list: (a, b, gap_vox); b = 'wall' / 'floor'."""
    out = []
    for i, a in enumerate(parts):
        for j in range(i + 1, len(parts)):
            b = parts[j]
            if np.linalg.norm(a.c - b.c) > 0.5 * (a.L + b.L) + limit:
                continue
            g = pair_gap(a, b)
            if g < limit:
                out.append((i, j, g))
        if with_wall:
            g = wall_gap(a, Rt)
            if g < limit:
                out.append((i, "wall", g))
        if with_floor:
            g = floor_gap(a)
            if g < limit:
                out.append((i, "floor", g))
    return out


# ------------------------------------------------------------------------------------------------------------------
# partial volume
def box_fraction(s, n, h):
    """Fraction of a k-cube of side h (centred on a point at signed distance s, unit gradient n (..., k)) lying on the
    negative side of the tangent plane: CDF of a sum of k uniforms, exact (k = 1, 2, 3)."""
    k = n.shape[-1]
    w = h * np.maximum(np.abs(n), 1e-3)
    W = w.sum(-1)
    y = -s + 0.5 * W
    acc = np.zeros_like(s)
    for mask in range(1 << k):
        sh = np.zeros_like(s)
        sign = 1.0
        for i in range(k):
            if mask >> i & 1:
                sh = sh + w[..., i]
                sign = -sign
        acc += sign * np.maximum(y - sh, 0.0) ** k
    acc /= math.factorial(k) * np.prod(w, axis=-1)
    return np.clip(np.where(y <= 0, 0.0, np.where(y >= W, 1.0, acc)), 0.0, 1.0)


def sub_offsets(sub, k):
    o = (np.arange(sub) + 0.5) / sub - 0.5
    g = np.stack(np.meshgrid(*([o] * k), indexing="ij"), -1).reshape(-1, k)
    return g


def particle_occupancy(parts_grid, shape, sub=3):
    """parts_grid: list of (segs (k,2,3) in grid (x,y,z) voxel coordinates, r). Returns float32 (nz,ny,nx)."""
    nz, ny, nx = shape
    occ = np.zeros(shape, np.float32)
    offs = sub_offsets(sub, 3)
    half_diag = math.sqrt(3) / 2
    for segs, r in parts_grid:
        lo = np.floor(segs.reshape(-1, 3).min(0) - r - 1).astype(int)
        hi = np.ceil(segs.reshape(-1, 3).max(0) + r + 1).astype(int) + 1
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [nx, ny, nz])
        if np.any(hi <= lo):
            continue
        xs = np.arange(lo[0], hi[0], dtype=float)
        ys = np.arange(lo[1], hi[1], dtype=float)
        zs = np.arange(lo[2], hi[2], dtype=float)
        Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], -1)
        sd, _ = point_segments_sd(pts, segs, r)
        frac = (sd < -half_diag).astype(np.float64)
        band = np.nonzero(np.abs(sd) <= half_diag)[0]
        if band.size:
            q = (pts[band][:, None, :] + offs[None]).reshape(-1, 3)
            sq, nq = point_segments_sd(q, segs, r)
            f = box_fraction(sq, nq, 1.0 / sub).reshape(band.size, -1).mean(1)
            frac[band] = f
        occ[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]] += frac.reshape(Z.shape).astype(np.float32)
    return occ


def disc_fraction_2d(ny, nx, ax, ay, radius, sub=4):
    """Fraction of each pixel (grid coords) inside the disc of `radius` about (ax, ay): 2-D exact line–square areas
    on sub² sub-squares."""
    Y, X = np.meshgrid(np.arange(ny, dtype=float), np.arange(nx, dtype=float), indexing="ij")
    out = np.zeros((ny, nx))
    rho = np.hypot(X - ax, Y - ay)
    out[rho < radius - 0.75] = 1.0
    band = np.abs(rho - radius) <= 0.75
    if band.any():
        px, py = X[band], Y[band]
        o = sub_offsets(sub, 2)
        qx = (px[:, None] + o[None, :, 0]).ravel()
        qy = (py[:, None] + o[None, :, 1]).ravel()
        dx, dy = qx - ax, qy - ay
        rq = np.maximum(np.hypot(dx, dy), 1e-12)
        n = np.stack([dx / rq, dy / rq], -1)
        f = box_fraction(rq - radius, n, 1.0 / sub).reshape(px.size, -1).mean(1)
        out[band] = f
    return out


def slab_fraction_z(nz, z_bottom, z_top):
    z = np.arange(nz, dtype=float)
    return np.clip(np.minimum(z + 0.5, z_top) - np.maximum(z - 0.5, z_bottom), 0.0, 1.0)


# ------------------------------------------------------------------------------------------------------------------
# blur
def gauss_kernel_1d(sigma):
    """Sampled Gaussian whose discrete variance is exactly sigma² (its width parameter found by bisection; they differ
    below ~0.7 voxel)."""
    R = int(math.ceil(4 * sigma)) + 1
    x = np.arange(-R, R + 1, dtype=float)

    def kern(s):
        k = np.exp(-0.5 * (x / s) ** 2)
        return k / k.sum()

    lo, hi = 1e-3, 2 * sigma + 1
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if (kern(mid) * x * x).sum() < sigma ** 2:
            lo = mid
        else:
            hi = mid
    return kern(0.5 * (lo + hi)).astype(np.float32)


def separable(img, k):
    out = img
    for ax in range(3):
        out = ndimage.correlate1d(out, k, axis=ax, mode="nearest")
    return out


def box_kernel_1d(sigma):
    def kern(a):
        R = int(math.ceil(a / 2 + 1))
        x = np.arange(-R, R + 1, dtype=float)
        k = np.clip(np.minimum(x + 0.5, a / 2) - np.maximum(x - 0.5, -a / 2), 0, None)
        return x, k / k.sum()

    lo, hi = 1e-6, 20 * sigma + 2
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        x, k = kern(mid)
        if (k * x * x).sum() < sigma ** 2:
            lo = mid
        else:
            hi = mid
    return kern(0.5 * (lo + hi))[1], 0.5 * (lo + hi)


def lorentz_kernel_3d(sigma):
    R = 4.0 * sigma
    n = int(math.ceil(R))
    x = np.arange(-n, n + 1, dtype=float)
    Z, Y, X = np.meshgrid(x, x, x, indexing="ij")
    r2 = X * X + Y * Y + Z * Z
    inside = r2 <= R * R

    def kern(g):
        k = np.where(inside, 1.0 / (1.0 + r2 / (g * g)) ** 2, 0.0)
        return k / k.sum()

    lo, hi = 1e-3, 10 * sigma
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if (kern(mid) * X * X).sum() < sigma ** 2:
            lo = mid
        else:
            hi = mid
    g = 0.5 * (lo + hi)
    return kern(g).astype(np.float32), g


def apply_psf(img, psf, sigma):
    info = {"psf": psf, "psf_sigma_vox": sigma}
    if sigma <= 0:
        return img, info
    if psf == "gaussian":
        return separable(img, gauss_kernel_1d(sigma)), info
    if psf == "twogauss":
        s1 = sigma / math.sqrt(2.6)
        info.update(sigma1_vox=s1, sigma2_vox=3 * s1, weights=[0.8, 0.2])
        return (0.8 * separable(img, gauss_kernel_1d(s1))
                + 0.2 * separable(img, gauss_kernel_1d(3 * s1))).astype(np.float32), info
    if psf == "box":
        k, a = box_kernel_1d(sigma)
        info.update(box_width_vox=a)
        return separable(img, k.astype(np.float32)), info
    if psf == "lorentzian":
        from scipy.signal import fftconvolve
        k, g = lorentz_kernel_3d(sigma)
        info.update(gamma_vox=g, truncation_radius_vox=4.0 * sigma)
        n = k.shape[0] // 2
        pad = np.pad(img, n, mode="edge")
        return fftconvolve(pad, k, mode="valid").astype(np.float32), info
    raise ValueError("unknown --psf " + psf)


# ------------------------------------------------------------------------------------------------------------------
# FBP simulation
def fbp_volume(img, air, contrast, views, dose, p_max, gain_sd, bh, rng):
    from skimage.transform import radon, iradon
    nz, ny, nx = img.shape
    assert nx == ny
    theta = np.linspace(0.0, 180.0, views, endpoint=False)
    mu = (img - air) / contrast
    sinos = np.empty((nz, nx, views), np.float32)
    for z in range(nz):
        sinos[z] = radon(mu[z].astype(float), theta=theta, circle=True, preserve_range=True)
    smax = float(sinos.max())
    mu0 = p_max / smax if smax > 0 else 1.0
    out = np.empty_like(img)
    for z in range(nz):
        p = mu0 * sinos[z].astype(float)
        p = p - bh * p * p
        gain = 1.0 + gain_sd * rng.standard_normal(nx) if gain_sd > 0 else np.ones(nx)
        I = rng.poisson(dose * gain[:, None] * np.exp(-p))
        pm = -np.log(np.maximum(I, 0.5) / dose)
        rec = iradon(pm, theta=theta, filter_name="ramp", circle=True, interpolation="linear",
                     preserve_range=True)
        out[z] = (air + contrast * rec / mu0).astype(np.float32)
    return out, {"mu0_per_vox": mu0, "max_line_integral": p_max}


# ------------------------------------------------------------------------------------------------------------------
def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out")
    ap.add_argument("--selftest", action="store_true")
    ap.add_argument("--kind", choices=["spheres", "hexapods"], default="spheres")
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--d-mm", type=float, default=3.0)
    ap.add_argument("--alpha", type=float, default=3.3)
    ap.add_argument("--d-spread", type=float, default=0.0)
    ap.add_argument("--voxel-mm", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tube-inner-mm", type=float, default=None)
    ap.add_argument("--wall-mm", type=float, default=None)
    ap.add_argument("--floor-mm", type=float, default=None)
    ap.add_argument("--no-tube", action="store_true")
    ap.add_argument("--no-floor", action="store_true")
    ap.add_argument("--wall-fraction", type=float, default=0.3)
    ap.add_argument("--gap-fraction", type=float, default=0.15)
    ap.add_argument("--drop-trials", type=int, default=24)
    ap.add_argument("--gap-min-vox", type=float, default=0.25)
    ap.add_argument("--gap-max-vox", type=float, default=3.0)
    ap.add_argument("--container-fraction", type=float, default=1.0)
    ap.add_argument("--air", type=float, default=24000.0)
    ap.add_argument("--particle", type=float, default=34000.0)
    ap.add_argument("--pv-sub", type=int, default=4)
    ap.add_argument("--psf", choices=["gaussian", "lorentzian", "box", "twogauss"], default="gaussian")
    ap.add_argument("--psf-sigma-vox", type=float, default=1.0)
    ap.add_argument("--cnr", type=float, default=10.0)
    ap.add_argument("--noise-corr-vox", type=float, default=0.0)
    ap.add_argument("--poisson", action="store_true")
    ap.add_argument("--cupping", type=float, default=0.0)
    ap.add_argument("--drift", type=float, default=0.0)
    ap.add_argument("--rings", type=float, default=0.0)
    ap.add_argument("--fbp", type=int, default=0, metavar="VIEWS")
    ap.add_argument("--dose", type=float, default=2e4)
    ap.add_argument("--p-max", type=float, default=2.0)
    ap.add_argument("--gain-sd", type=float, default=0.0)
    ap.add_argument("--beam-hardening", type=float, default=0.0)
    ap.add_argument("--margin-vox", type=float, default=None)
    ap.add_argument("--measure", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    return ap.parse_args(argv)


def measure_cnr(vol, occ_p, occ_all, sigma, r_min, fov_mask=None):
    mat = occ_all > 1e-6
    dist_air = ndimage.distance_transform_edt(~mat)
    air = dist_air >= 3.0 + 3.0 * sigma
    if fov_mask is not None:
        air &= fov_mask
    depth = min(max(r_min - 1.0, 1.0), 1.0 + 2.5 * sigma)
    inner = ndimage.distance_transform_edt(occ_p >= 1.0 - 1e-6) >= depth
    va = vol[air].astype(float)
    vp = vol[inner].astype(float)
    res = {"air_voxels": int(va.size), "particle_voxels": int(vp.size), "interior_depth_vox": depth}
    if va.size > 10 and vp.size > 10:
        sa = float(va.std())
        res.update(air_mean=float(va.mean()), air_std=sa, particle_mean=float(vp.mean()),
                   particle_std=float(vp.std()), contrast=float(vp.mean() - va.mean()),
                   cnr=float((vp.mean() - va.mean()) / sa) if sa > 0 else float("inf"))
    return res


def render(a):
    t0 = time.time()
    rng = np.random.default_rng(a.seed)
    v = a.voxel_mm
    d_nom = a.d_mm / v
    hexa = a.kind == "hexapods"
    d_list = d_nom * rng.uniform(1 - a.d_spread, 1 + a.d_spread, a.n) if a.d_spread > 0 else np.full(a.n, d_nom)
    L_nom = a.alpha * d_nom * (1 + a.d_spread) if hexa else d_nom * (1 + a.d_spread)
    Rt = (a.tube_inner_mm / v) if a.tube_inner_mm else (1.25 * L_nom if hexa else 2.2 * L_nom)
    wall = (a.wall_mm / v) if a.wall_mm else max(0.35 * d_nom, 3.0)
    floor_t = (a.floor_mm / v) if a.floor_mm else max(0.5 * d_nom, 5.0)
    tube = not a.no_tube
    floor = not a.no_floor
    sigma = a.psf_sigma_vox

    # ---- packing (lab frame, voxel units)
    if hexa:
        parts, infl = pack_hexapods(rng, a.n, d_list, a.alpha, Rt, a.wall_fraction, a.gap_fraction,
                                    a.gap_min_vox, a.gap_max_vox, a.drop_trials)
    else:
        C, Rr, infl = pack_spheres(rng, a.n, d_list, Rt, a.wall_fraction, a.gap_fraction, a.gap_min_vox,
                                   a.gap_max_vox)
        parts = [Particle(C[i], np.eye(3), 2 * Rr[i], 2 * Rr[i], "sphere") for i in range(a.n)]
    t_pack = time.time() - t0
    gaps = all_gaps(parts, Rt, with_wall=not a.no_tube, with_floor=not a.no_floor)
    gap_check = {
        "min_gap_vox": float(min([g for (_, _, g) in gaps] + [math.inf])),
        "pp_contacts": sum(1 for (_, b, g) in gaps if not isinstance(b, str) and g <= 0),
        "wall_contacts": sum(1 for (_, b, g) in gaps if b == "wall" and g <= 0),
        "floor_contacts": sum(1 for (_, b, g) in gaps if b == "floor" and g <= 0),
        "pp_near_0_1vox": sum(1 for (_, b, g) in gaps if not isinstance(b, str) and 0 < g < 1),
        "pp_near_1_3vox": sum(1 for (_, b, g) in gaps if not isinstance(b, str) and 1 <= g < 3),
        "wall_near_0_3vox": sum(1 for (_, b, g) in gaps if b == "wall" and 0 < g < 3),
        "floor_near_0_3vox": sum(1 for (_, b, g) in gaps if b == "floor" and 0 < g < 3),
    }
    if gap_check["min_gap_vox"] < -10 * EPS:
        raise RuntimeError("packing overlaps: min gap %g voxel" % gap_check["min_gap_vox"])

    # ---- grid
    margin = a.margin_vox if a.margin_vox is not None else 4.0 + 3.0 * sigma
    r_out = Rt + wall if tube else Rt
    nxy = int(math.ceil(2 * (r_out + margin)))
    ax = (nxy - 1) / 2 + 0.31
    ay = (nxy - 1) / 2 - 0.17
    lows = [p.c[2] + p.endpoints_off()[:, 2].min() - p.r for p in parts]
    tops = [p.c[2] + p.endpoints_off()[:, 2].max() + p.r for p in parts]
    z_bottom = (-floor_t + 1.0) if floor else (min(lows) - margin)
    nz = int(math.ceil(max(tops) + margin - z_bottom)) + 1
    origin_vox = np.array([-ax, -ay, z_bottom])     # lab vox of voxel [0,0,0]
    shape = (nz, nxy, nxy)

    # ---- ideal image
    pg = [(p.segs() - origin_vox, p.r) for p in parts]
    occ_p = particle_occupancy(pg, shape, a.pv_sub)
    occ_c = np.zeros(shape, np.float32)
    zf = -origin_vox[2]  # grid z of floor top
    din = disc_fraction_2d(nxy, nxy, ax, ay, Rt) if tube else np.ones((nxy, nxy))
    if tube:
        dout = disc_fraction_2d(nxy, nxy, ax, ay, Rt + wall)
        occ_c += (dout - din).astype(np.float32)[None]
    if floor:
        occ_c += (slab_fraction_z(nz, zf - floor_t, zf)[:, None, None] * din[None]).astype(np.float32)
    contrast = a.particle - a.air
    img = (a.air + contrast * (occ_p + a.container_fraction * occ_c)).astype(np.float32)
    t_ideal = time.time() - t0 - t_pack

    img, psf_info = apply_psf(img, a.psf, sigma)
    t_blur = time.time() - t0 - t_pack - t_ideal

    # ---- artefacts (additive, fractions of the contrast)
    Yg, Xg = np.meshgrid(np.arange(nxy, dtype=np.float32), np.arange(nxy, dtype=np.float32), indexing="ij")
    rho = np.hypot(Xg - ax, Yg - ay)
    art = np.zeros(shape, np.float32)
    if a.cupping:
        art += (-a.cupping * contrast * np.clip(1 - (rho / r_out) ** 2, 0, None))[None]
    if a.drift:
        art += (a.drift * contrast * (np.arange(nz, dtype=np.float32) / max(nz - 1, 1) - 0.5))[:, None, None]
    if a.rings:
        amp = rng.standard_normal(int(rho.max()) + 2)
        art += (a.rings * contrast * amp[rho.astype(int)]).astype(np.float32)[None]

    fbp_info = None
    if a.fbp > 0:
        vol, fbp_info = fbp_volume(img, a.air, contrast, a.fbp, a.dose, a.p_max, a.gain_sd, a.beam_hardening, rng)
        vol += art
    else:
        vol = img + art
        if a.cnr and math.isfinite(a.cnr) and a.cnr > 0:
            s_air = contrast / a.cnr
            noise = rng.standard_normal(shape, dtype=np.float32)
            if a.noise_corr_vox > 0:
                noise = ndimage.gaussian_filter(noise, a.noise_corr_vox, mode="wrap")
                noise /= noise.std()
            if a.poisson:
                noise *= np.sqrt(np.maximum(img, 1.0) / a.air)
            vol = vol + s_air * noise
    clipped = int(np.count_nonzero((vol < 0) | (vol > 65535)))
    vol16 = np.clip(np.rint(vol), 0, 65535).astype("<u2")
    t_noise = time.time() - t0 - t_pack - t_ideal - t_blur

    fov = (rho < nxy / 2 - 2)[None] if a.fbp > 0 else None
    meas = measure_cnr(vol16, occ_p, occ_p + occ_c, sigma, 0.5 * float(min(d_list)), fov)

    # ---- write
    os.makedirs(a.out, exist_ok=True)
    vol16.tofile(os.path.join(a.out, "volume.raw"))
    with open(os.path.join(a.out, "volume.raw.json"), "w") as f:
        json.dump({"shape": list(shape), "dtype": "uint16", "voxel_size_mm": v, "byte_order": "little"}, f)

    shapes, shape_index, particles = [], {}, []
    for i, p in enumerate(parts):
        key = (round(p.d * v, 12), round(p.L * v, 12))
        if key not in shape_index:
            shape_index[key] = len(shapes)
            shapes.append({"kind": "hexapod", "d_mm": p.d * v, "L_mm": p.L * v} if hexa
                          else {"kind": "sphere", "d_mm": p.d * v})
        particles.append({"id": i, "shape": shape_index[key], "centre_mm": list(map(float, p.c * v)),
                          "rotation": [list(map(float, row)) for row in p.R]})
    elapsed = time.time() - t0
    meta = {
        "generator": "tests/peers/independent_render.py (independent of libct's renderer)",
        "params": {k: (val if not isinstance(val, float) or math.isfinite(val) else str(val))
                   for k, val in vars(a).items() if k not in ("out",)},
        "d_vox": d_nom, "L_vox": (a.alpha * d_nom if hexa else d_nom),
        "tube_inner_vox": Rt, "tube_wall_vox": wall, "floor_thickness_vox": floor_t,
        "container_grey": a.air + a.container_fraction * contrast,
        "psf_info": psf_info, "fbp_info": fbp_info, "clipped_voxels": clipped,
        "contact_overlap_vox": EPS,
        "designed_gaps": [{"id": i, "gap_vox": g} for i, g in enumerate(infl) if g > 0],
        "gap_check": gap_check,
        "pairs": [{"a": i, "b": (b if isinstance(b, str) else int(b)), "gap_vox": g} for (i, b, g) in gaps],
        "measured": meas,
        "timing_s": {"pack": t_pack, "ideal": t_ideal, "blur": t_blur, "noise_or_fbp": t_noise, "total": elapsed},
    }
    scene = {"format": "ct-scene", "version": 1,
             "volume": {"shape": list(shape), "voxel_mm": v, "origin_mm": list(map(float, origin_vox * v))},
             "shapes": shapes, "particles": particles, "meta": meta}
    if tube:
        scene["tubes"] = [{"axis_point_mm": [0.0, 0.0, 0.0], "axis_dir": [0.0, 0.0, 1.0],
                           "inner_radius_mm": Rt * v, "outer_radius_mm": (Rt + wall) * v}]
    if floor:
        scene["floor"] = {"z_mm": 0.0, "thickness_mm": floor_t * v}
    with open(os.path.join(a.out, "scene.json"), "w") as f:
        json.dump(scene, f, indent=1)
    return {"shape": list(shape), "measured": meas, "gap_check": gap_check, "time_s": elapsed,
            "timing_s": meta["timing_s"], "out": a.out}


def selftest():
    """Checks of this renderer against brute force and closed forms; prints one line each, returns 0 when all pass."""
    rng = np.random.default_rng(11)
    ok = True

    def report(name, passed, text):
        nonlocal ok
        ok &= bool(passed)
        print("%-34s %s  %s" % (name, "ok  " if passed else "FAIL", text))

    # 1. segment-segment distance vs a dense point-to-segment scan
    worst_under, worst_over = 0.0, 0.0
    for _ in range(200):
        P = rng.normal(size=(2, 3)) * 3
        Q = rng.normal(size=(2, 3)) * 3
        if rng.random() < 0.2:
            Q[1] = Q[0]
        if rng.random() < 0.2:
            P[1] = P[0] + (Q[1] - Q[0]) * rng.uniform(0.5, 2)   # parallel
        d = seg_seg_distance(P[0], P[1], Q[0], Q[1])
        t = np.linspace(0, 1, 4001)
        a_pts = P[0] + t[:, None] * (P[1] - P[0])
        bd = point_segments_sd(a_pts, np.array([Q]), 0.0)[0].min()
        worst_under = min(worst_under, bd - d)
        worst_over = max(worst_over, bd - d)
    report("segment distance", worst_under > -1e-12 and worst_over < 1e-4,
           "brute − exact in [%.1e, %.1e]" % (worst_under, worst_over))

    # 2. partial volume of one hexapod, per voxel, vs 16^3-point sampling
    P = Particle(np.array([24.3, 23.8, 24.1]), random_rotation(rng), 10.0, 33.0, "hexapod")
    shape = (48, 48, 48)
    occ = particle_occupancy([(P.segs(), P.r)], shape, 4).astype(float).ravel()
    Z, Y, X = np.meshgrid(*[np.arange(n, dtype=float) for n in shape], indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], -1)
    sd, _ = point_segments_sd(pts, P.segs(), P.r)
    band = np.nonzero(np.abs(sd) < 0.9)[0][::3]
    o = sub_offsets(16, 3)
    bf = np.empty(band.size)
    for k0 in range(0, band.size, 500):
        bb = band[k0:k0 + 500]
        sq, _ = point_segments_sd((pts[bb][:, None] + o[None]).reshape(-1, 3), P.segs(), P.r)
        bf[k0:k0 + 500] = (sq < 0).reshape(bb.size, -1).mean(1)
    e = occ[band] - bf
    report("partial volume (hexapod voxels)", abs(e.mean()) < 2e-3 and np.quantile(np.abs(e), 0.99) < 0.01,
           "vs 16^3 sampling: mean %.1e, p99 %.4f, max %.4f (of the contrast)"
           % (e.mean(), np.quantile(np.abs(e), 0.99), np.abs(e).max()))

    # 2b. the tube's 2-D coverage: disc areas against pi R^2
    errs = []
    for R in (17.3, 20.0, 31.77):
        f2 = disc_fraction_2d(80, 80, 39.31, 38.83, R)
        errs.append(f2.sum() / (math.pi * R * R) - 1)
    report("disc coverage (tube, floor)", max(map(abs, errs)) < 1e-4,
           "area / (pi R^2) - 1: " + ", ".join("%.1e" % e for e in errs))

    # 3. one sphere, full render path: mean grey over the box = air + contrast * V_sphere / V_box, every PSF
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        for psf in ("gaussian", "box", "twogauss", "lorentzian"):
            a = parse_args(["--out", tmp, "--n", "1", "--no-tube", "--no-floor", "--cnr", "0", "--psf", psf,
                            "--d-mm", "2.75", "--voxel-mm", "0.25", "--seed", "3", "--margin-vox", "9"])
            render(a)
            sc = json.load(open(os.path.join(tmp, "scene.json")))
            vol = np.fromfile(os.path.join(tmp, "volume.raw"), "<u2").reshape(sc["volume"]["shape"]).astype(float)
            V = math.pi / 6 * 11.0 ** 3
            expect = a.air + (a.particle - a.air) * V / vol.size
            err = (vol.mean() - expect) / ((a.particle - a.air) * V / vol.size)
            report("sphere box mean, psf " + psf, abs(err) < 2e-3,
                   "mean %.3f vs %.3f: relative error of the sphere's signal %.1e" % (vol.mean(), expect, err))

    # 4. PSF second moments
    for psf in ("gaussian", "box", "twogauss", "lorentzian"):
        for sg in (0.5, 1.0, 1.5):
            img = np.zeros((41, 41, 41), np.float32)
            img[20, 20, 20] = 1.0
            k, _ = apply_psf(img, psf, sg)
            x = np.arange(41) - 20.0
            var = float((k.sum((0, 1)) * x * x).sum() / k.sum())
            report("psf %s sigma %.1f" % (psf, sg), abs(math.sqrt(var) / sg - 1) < 0.01,
                   "per-axis sd %.3f" % math.sqrt(var))

    # 5. packings: no overlap, contacts at gap −EPS, checked with sampled centrelines
    for kind in ("spheres", "hexapods"):
        n = 25 if kind == "spheres" else 12
        d_list = np.full(n, 10.0) * rng.uniform(0.75, 1.25, n)
        Rt = 25.0 if kind == "spheres" else 30.0
        if kind == "spheres":
            C, Rr, _ = pack_spheres(rng, n, d_list, Rt, 0.3, 0.2, 0.25, 3.0)
            parts = [Particle(C[i], np.eye(3), 2 * Rr[i], 2 * Rr[i], "sphere") for i in range(n)]
        else:
            parts, _ = pack_hexapods(rng, n, d_list, 3.3, Rt, 0.3, 0.2, 0.25, 3.0, 8)
        gaps = all_gaps(parts, Rt)
        ncont = sum(1 for (_, _, g) in gaps if g <= 0)
        worst = 0.0
        t = np.linspace(0, 1, 3001)[:, None]
        for (i, b, g) in gaps:
            if isinstance(b, str) or g > 0.5:
                continue
            A, B = parts[i], parts[b]
            sa = A.segs()
            pa = np.concatenate([s0 + t * (s1 - s0) for s0, s1 in sa])
            dmin = point_segments_sd(pa, B.segs(), 0.0)[0].min() - A.r - B.r
            worst = max(worst, abs(dmin - g))
        mn = min(g for (_, _, g) in gaps)
        report("packing " + kind, mn > -2 * EPS and ncont > n and worst < 1e-4,
               "%d contacts (gap <= 0), min gap %.2e voxel, sampled-centreline gap differs by <= %.1e"
               % (ncont, mn, worst))
    print("selftest:", "passed" if ok else "FAILED")
    return 0 if ok else 1


def main(argv=None):
    a = parse_args(argv)
    if a.selftest:
        return selftest()
    if not a.out:
        print("--out DIR is required", file=sys.stderr)
        return 2
    res = render(a)
    if a.measure:
        print(json.dumps(res["measured"] | {"shape": res["shape"], "time_s": round(res["time_s"], 2)}))
    elif not a.quiet:
        print("wrote %s: shape %s, %.1f s, measured CNR %s, contacts pp/wall/floor %d/%d/%d" % (
            a.out, res["shape"], res["time_s"], round(res["measured"].get("cnr", float("nan")), 2),
            res["gap_check"]["pp_contacts"], res["gap_check"]["wall_contacts"], res["gap_check"]["floor_contacts"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
