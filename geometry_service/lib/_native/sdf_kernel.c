/* Exact banded distances to triangles on a grid, then closest-triangle propagation by fast sweeping
 * (the approach of Bridson's makelevelset3): every voxel keeps the index of the nearest triangle found so far;
 * sweeps in the 8 octant orders offer each voxel its causal neighbours' triangles, scored exactly.
 * Built on first use by geometry_service/lib/native.py (cc -O3 -shared). Unsigned squared distances. */
#include <math.h>
#include <stddef.h>

/* A triangle record (TREC doubles, built by native.py): a, ab = b - a, ac = c - a, the unit normal n (all zero for
 * a degenerate triangle), ab.ab, ab.ac, ac.ac, n.a. */
#define TREC 16

/* squared distance from p to the segment from a along e (to a + e) */
static double seg_d2(const double *p, const double *a, const double *e) {
    double q0 = p[0] - a[0], q1 = p[1] - a[1], q2 = p[2] - a[2];
    double ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2], s = ee > 0 ? (q0 * e[0] + q1 * e[1] + q2 * e[2]) / ee : 0;
    s = s < 0 ? 0 : (s > 1 ? 1 : s);
    q0 -= s * e[0]; q1 -= s * e[1]; q2 -= s * e[2];
    return q0 * q0 + q1 * q1 + q2 * q2;
}

/* squared distance from p to a degenerate triangle (a zero normal in its record: no area, or a sliver that
 * native.triangle_records was told to treat so): the nearest of its three edges, where Ericson's regions divide by
 * the vanishing area */
static double degenerate_d2(const double *p, const double *t) {
    const double *a = t, *ab = t + 3, *ac = t + 6;
    double b[3] = {a[0] + ab[0], a[1] + ab[1], a[2] + ab[2]}, bc[3] = {ac[0] - ab[0], ac[1] - ab[1], ac[2] - ab[2]};
    return fmin(seg_d2(p, a, ab), fmin(seg_d2(p, a, ac), seg_d2(p, b, bc)));
}

/* squared distance from p to triangle record t: Ericson RTCD 5.1.5's regions, with the edge dot products
 * from the record (bp = ap - ab, cp = ap - ac) and the face region as the squared plane distance */
static double tri_d2(const double *p, const double *t) {
    const double *ab = t + 3, *ac = t + 6, *n = t + 9;
    double ap0 = p[0] - t[0], ap1 = p[1] - t[1], ap2 = p[2] - t[2];
    double d1 = ab[0] * ap0 + ab[1] * ap1 + ab[2] * ap2, d2 = ac[0] * ap0 + ac[1] * ap1 + ac[2] * ap2;
    double q0, q1, q2;
    if (d1 <= 0 && d2 <= 0) return ap0 * ap0 + ap1 * ap1 + ap2 * ap2;
    double d3 = d1 - t[12], d4 = d2 - t[13];
    if (d3 >= 0 && d4 <= d3) { q0 = ap0 - ab[0]; q1 = ap1 - ab[1]; q2 = ap2 - ab[2]; return q0 * q0 + q1 * q1 + q2 * q2; }
    double d5 = d1 - t[13], d6 = d2 - t[14];
    if (d6 >= 0 && d5 <= d6) { q0 = ap0 - ac[0]; q1 = ap1 - ac[1]; q2 = ap2 - ac[2]; return q0 * q0 + q1 * q1 + q2 * q2; }
    double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        double v = d1 / (d1 - d3);
        q0 = ap0 - v * ab[0]; q1 = ap1 - v * ab[1]; q2 = ap2 - v * ab[2];
    } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        double w = d2 / (d2 - d6);
        q0 = ap0 - w * ac[0]; q1 = ap1 - w * ac[1]; q2 = ap2 - w * ac[2];
    } else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        q0 = ap0 - ab[0] - w * (ac[0] - ab[0]); q1 = ap1 - ab[1] - w * (ac[1] - ab[1]);
        q2 = ap2 - ab[2] - w * (ac[2] - ab[2]);
    } else if (n[0] != 0.0 || n[1] != 0.0 || n[2] != 0.0) {
        double s = n[0] * ap0 + n[1] * ap1 + n[2] * ap2;
        return s * s;
    } else {
        double den = 1.0 / (va + vb + vc), v = vb * den, w = vc * den;
        q0 = ap0 - ab[0] * v - ac[0] * w; q1 = ap1 - ab[1] * v - ac[1] * w; q2 = ap2 - ab[2] * v - ac[2] * w;
    }
    return q0 * q0 + q1 * q1 + q2 * q2;
}

/* tri_d2 where a degenerate record (a zero normal) is taken as its edges from the start (the truncated SDF, whose
 * records mark slivers so: their edge regions too are rounding); the whole SDF keeps tri_d2 as it was */
static inline double tri_d2_edges(const double *p, const double *t) {
    const double *n = t + 9;
    if (n[0] == 0.0 && n[1] == 0.0 && n[2] == 0.0) return degenerate_d2(p, t);
    return tri_d2(p, t);
}

/* the squared distance from p to the triangle's plane: a lower bound of tri_d2 (zero for a degenerate one) */
static inline double plane_d2(const double *p, const double *t) {
    double s = t[9] * p[0] + t[10] * p[1] + t[11] * p[2] - t[15];
    return s * s;
}

static int clampi(int v, int lo, int hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* the voxels [lo, hi] (inclusive, per axis) within pad of the bounds of triangle v (9 doubles) */
static void voxel_box(const double *v, const double *origin, const double *h, const long *shape, double pad, int *lo,
                      int *hi) {
    for (int ax = 0; ax < 3; ax++) {
        double mn = fmin(v[ax], fmin(v[3 + ax], v[6 + ax])), mx = fmax(v[ax], fmax(v[3 + ax], v[6 + ax]));
        lo[ax] = clampi((int)ceil((mn - pad - origin[ax]) / h[ax]), 0, (int)shape[ax] - 1);
        hi[ax] = clampi((int)floor((mx + pad - origin[ax]) / h[ax]), -1, (int)shape[ax] - 1);
    }
}

/* The band of one triangle (vertices v, record r, index t): every voxel within band of its bounds is scored unless
 * its plane is no nearer than the voxel's best; with mark, only voxels marked 1 when only_dirty, and an improved
 * voxel is marked 2. */
static void band_one(const double *v, const double *r, long t, const double *origin, const double *h,
                     const long *shape, double band, int only_dirty, double *best_d2, long *best_tri,
                     unsigned char *mark) {
    long ny = shape[1], nz = shape[2];
    int lo[3], hi[3];
    voxel_box(v, origin, h, shape, band, lo, hi);
    for (int i = lo[0]; i <= hi[0]; i++)
        for (int j = lo[1]; j <= hi[1]; j++)
            for (int k = lo[2]; k <= hi[2]; k++) {
                long idx = ((long)i * ny + j) * nz + k;
                if (only_dirty && !(mark[idx] & 1)) continue;
                double p[3] = {origin[0] + i * h[0], origin[1] + j * h[1], origin[2] + k * h[2]};
                if (plane_d2(p, r) >= best_d2[idx]) continue; /* not nearer than the best so far */
                double d2 = tri_d2(p, r);
                if (d2 < best_d2[idx]) {
                    best_d2[idx] = d2;
                    best_tri[idx] = t;
                    if (mark) mark[idx] |= 2;
                }
            }
}

/* tri (ntri, 9): the vertices; rec (ntri, TREC) their records. best_d2 (n, filled with +inf) and best_tri (n,
 * filled with -1) are updated in place. */
void sdf_band(const double *tri, const double *rec, long ntri, const double *origin, const double *h,
              const long *shape, double band, double *best_d2, long *best_tri) {
    for (long t = 0; t < ntri; t++)
        band_one(tri + 9 * t, rec + TREC * t, t, origin, h, shape, band, 0, best_d2, best_tri, NULL);
}

/* rec: the triangle records. The neighbour nidx's triangle is scored for the voxel idx at p unless its plane is
 * already no nearer than the voxel's best (a bounding sphere test before it rejected under 1 % of the pairs and
 * cost a square root per voxel: dropped, the same distances bit for bit) */
static inline void check(const double *rec, const double *p, long idx, long nidx, double *best_d2, long *best_tri) {
    long t = best_tri[nidx];
    if (t < 0 || t == best_tri[idx]) return;
    const double *r = rec + TREC * t;
    if (plane_d2(p, r) >= best_d2[idx]) return;
    double d2 = tri_d2(p, r);
    if (d2 < best_d2[idx]) { best_d2[idx] = d2; best_tri[idx] = t; }
}

void sdf_sweep(const double *rec, const double *origin, const double *h, const long *shape,
               int rounds, int diagonals, double band, double *best_d2, long *best_tri) {
    double final_d2 = band * band;
    long nx = shape[0], ny = shape[1], nz = shape[2];
    for (int r = 0; r < rounds; r++)
        for (int oct = 0; oct < 8; oct++) {
            int di = (oct & 1) ? -1 : 1, dj = (oct & 2) ? -1 : 1, dk = (oct & 4) ? -1 : 1;
            long i0 = di > 0 ? 1 : nx - 2, j0 = dj > 0 ? 1 : ny - 2, k0 = dk > 0 ? 1 : nz - 2;
            for (long i = i0; i >= 0 && i < nx; i += di)
                for (long j = j0; j >= 0 && j < ny; j += dj)
                    for (long k = k0; k >= 0 && k < nz; k += dk) {
                        long idx = (i * ny + j) * nz + k;
                        if (best_d2[idx] <= final_d2) continue; /* exact from the band */
                        long a = ((i - di) * ny + j) * nz + k, b = (i * ny + (j - dj)) * nz + k;
                        long c = (i * ny + j) * nz + (k - dk);
                        long t0 = best_tri[idx];
                        /* all causal neighbours hold this voxel's triangle: nothing to offer (the common case) */
                        if (!diagonals && best_tri[a] == t0 && best_tri[b] == t0 && best_tri[c] == t0) continue;
                        double p[3] = {origin[0] + i * h[0], origin[1] + j * h[1], origin[2] + k * h[2]};
                        /* each distinct triangle once: scoring one again gives the same distance */
                        long ta = best_tri[a], tb = best_tri[b], tc = best_tri[c];
                        check(rec, p, idx, a, best_d2, best_tri);
                        if (tb != ta) check(rec, p, idx, b, best_d2, best_tri);
                        if (tc != ta && tc != tb) check(rec, p, idx, c, best_d2, best_tri);
                        if (diagonals) {
                            check(rec, p, idx, ((i - di) * ny + (j - dj)) * nz + k, best_d2, best_tri);
                            check(rec, p, idx, ((i - di) * ny + j) * nz + (k - dk), best_d2, best_tri);
                            check(rec, p, idx, (i * ny + (j - dj)) * nz + (k - dk), best_d2, best_tri);
                            check(rec, p, idx, ((i - di) * ny + (j - dj)) * nz + (k - dk), best_d2, best_tri);
                        }
                    }
        }
}

/* The crossings of vertical lines through the voxel columns, offset by (jx, jy) so that no line meets an edge or a
 * vertex exactly, with the triangles: counts (nx*ny*(nz+1)), where given, counts them per column and voxel layer
 * (crossing z in (z[k-1], z[k]] at k); tops (nx*ny), where given, keeps each line's highest crossing z. */
static void cross_one(const double *v, const double *origin, const double *h, const long *shape, double jx,
                      double jy, int *counts, double *tops, unsigned char *touched) {
    long ny = shape[1], nz = shape[2];
    double x0 = v[0], y0 = v[1], z0 = v[2], x1 = v[3], y1 = v[4], z1 = v[5], x2 = v[6], y2 = v[7], z2 = v[8];
    double det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2);
    if (fabs(det) < 1e-300) return;
    int lo[2], hi[2];
    for (int ax = 0; ax < 2; ax++) {
        double mn = fmin(v[ax], fmin(v[3 + ax], v[6 + ax])), mx = fmax(v[ax], fmax(v[3 + ax], v[6 + ax]));
        lo[ax] = clampi((int)ceil((mn - origin[ax]) / h[ax]) - 1, 0, (int)shape[ax] - 1);
        hi[ax] = clampi((int)floor((mx - origin[ax]) / h[ax]) + 1, -1, (int)shape[ax] - 1);
    }
    for (int i = lo[0]; i <= hi[0]; i++)
        for (int j = lo[1]; j <= hi[1]; j++) {
            double x = origin[0] + i * h[0] + jx, y = origin[1] + j * h[1] + jy;
            double l0 = ((y1 - y2) * (x - x2) + (x2 - x1) * (y - y2)) / det;
            double l1 = ((y2 - y0) * (x - x2) + (x0 - x2) * (y - y2)) / det;
            double l2 = 1.0 - l0 - l1;
            if (!(l0 > 0 && l1 > 0 && l2 > 0)) continue;
            double zc = l0 * z0 + l1 * z1 + l2 * z2;
            long col = (long)i * ny + j;
            if (tops && zc > tops[col]) tops[col] = zc;
            if (counts) {
                long k0 = (long)floor((zc - origin[2]) / h[2]) + 1;
                if (k0 < 0) k0 = 0;
                if (k0 > nz) k0 = nz;
                counts[col * (nz + 1) + k0] += 1;
                if (touched) touched[col] = 1;
            }
        }
}

static void crossings(const double *tri, long ntri, const double *origin, const double *h, const long *shape,
                      double jx, double jy, int *counts, double *tops) {
    for (long t = 0; t < ntri; t++) cross_one(tri + 9 * t, origin, h, shape, jx, jy, counts, tops, NULL);
}

/* Inside mask by parity of the crossings along +z (see crossings). inside (n) is zeroed by the caller; counts
 * (nx*ny*(nz+1)) too. */
void sdf_parity(const double *tri, long ntri, const double *origin, const double *h, const long *shape,
                double jx, double jy, int *counts, unsigned char *inside) {
    long nx = shape[0], ny = shape[1], nz = shape[2];
    crossings(tri, ntri, origin, h, shape, jx, jy, counts, NULL);
    for (long i = 0; i < nx; i++)
        for (long j = 0; j < ny; j++) {
            int c = 0;
            for (long k = 0; k < nz; k++) {
                c += counts[(i * ny + j) * (nz + 1) + k];
                inside[(i * ny + j) * nz + k] = (unsigned char)(c & 1);
            }
        }
}

/* The highest crossing z of the same lines with the triangles, per voxel column: tops (nx*ny) is filled with -inf
 * by the caller and keeps it where a line crosses nothing. */
void sdf_column_tops(const double *tri, long ntri, const double *origin, const double *h, const long *shape,
                     double jx, double jy, double *tops) {
    crossings(tri, ntri, origin, h, shape, jx, jy, NULL, tops);
}

/* ---------------------------------------------------------------------------------------------------------------
 * Incremental update (geometry_service/lib/sdf_incremental.py): after a change of the mesh inside a region, the
 * voxels whose triangle left the table are reset, the band is scored again for the triangles near the region, and
 * the closest triangles are propagated from what changed by a work list (each improvement offered to the 6
 * neighbours), instead of sweeping the whole grid.
 * mark bits: 1 the voxel's triangle was dropped (reset), 2 its value changed, 4 it is in the queue. */

/* best_tri through remap (old table index -> new index, -1 dropped). A voxel whose triangle was dropped takes the
 * best of that triangle's replacements (cand_start / cand_ids, CSR by old index, new indices: the added triangles in
 * its plane that overlap it) when one is no farther than its distance was (up to rounding: the surface where its
 * closest point lay is still there), marked 2 when nearer; else it is reset and marked 1. last (one per old
 * triangle, filled with -1) is scratch: the replacement the last voxel of that triangle took, tried first. A reset
 * voxel's distance becomes reset_d2 (+inf; the truncation squared for the truncated SDF). */
void sdf_remap(long n, const long *remap, const long *cand_start, const long *cand_ids, const double *rec,
               const double *origin, const double *h, const long *shape, double reset_d2, double *best_d2,
               long *best_tri, unsigned char *mark, long *last) {
    long ny = shape[1], nz = shape[2];
    for (long v = 0; v < n; v++) {
        long t = best_tri[v];
        if (t < 0) continue;
        long m = remap[t];
        best_tri[v] = m;
        if (m >= 0) continue;
        double old = best_d2[v], bd = INFINITY, slack = 1e-9 * old + 1e-24;
        long bt = -1;
        if (cand_start[t + 1] > cand_start[t]) {
            long i = v / (ny * nz), j = (v / nz) % ny, k = v % nz;
            double p[3] = {origin[0] + i * h[0], origin[1] + j * h[1], origin[2] + k * h[2]};
            if (last[t] >= 0) { /* the voxels of one triangle come in order: their closest points lie near */
                double d2 = tri_d2(p, rec + TREC * last[t]);
                if (d2 <= old + slack) { bd = d2; bt = last[t]; }
            }
            if (bt < 0)
                for (long q = cand_start[t]; q < cand_start[t + 1]; q++) {
                    long c = cand_ids[q];
                    double d2 = tri_d2(p, rec + TREC * c);
                    if (d2 < bd) { bd = d2; bt = c; }
                }
        }
        if (bt >= 0 && bd <= old + slack) {
            best_d2[v] = bd; best_tri[v] = bt; last[t] = bt;
            if (bd < old - slack) mark[v] |= 2;
        } else {
            best_d2[v] = reset_d2; best_tri[v] = -1; mark[v] |= 1;
        }
    }
}

/* the band of the triangles ids (nids) of the table (tri, rec); with only_dirty, only voxels marked 1 are scored
 * (the others already hold a value no worse than these triangles'). An improved voxel is marked 2. */
void sdf_band_ids(const double *tri, const double *rec, const long *ids, long nids, const double *origin,
                  const double *h, const long *shape, double band, int only_dirty, double *best_d2, long *best_tri,
                  unsigned char *mark) {
    for (long q = 0; q < nids; q++) {
        long t = ids[q];
        band_one(tri + 9 * t, rec + TREC * t, t, origin, h, shape, band, only_dirty, best_d2, best_tri, mark);
    }
}

/* Propagation by a work list from the voxels marked 2 and from the valid neighbours of the reset (marked 1) voxels
 * beyond the band: a voxel in the queue offers its triangle to its 6 neighbours beyond the band (d2 > band^2);
 * one that improves is marked 2 and queued. queue (n) is scratch. Returns the number of voxels processed, or -1
 * when a reset voxel is left without a triangle (nothing reached it). */
long sdf_propagate(const double *rec, const double *origin, const double *h, const long *shape, double band,
                   double *best_d2, long *best_tri, unsigned char *mark, long *queue) {
    long nx = shape[0], ny = shape[1], nz = shape[2], n = nx * ny * nz;
    double final_d2 = band * band;
    long head = 0, tail = 0, count = 0, processed = 0;
    long step[3] = {ny * nz, nz, 1};
    long dims[3] = {nx, ny, nz};
    /* a queue entry packs the voxel's coordinates (21 bits each): no divisions per pop */
#define PACK(i, j, k) (((long)(i) << 42) | ((long)(j) << 21) | (long)(k))
#define PUSH(v, i, j, k) do { if (!(mark[v] & 4) && best_tri[v] >= 0) { mark[v] |= 4; queue[tail] = PACK(i, j, k); \
        if (++tail == n) tail = 0; count++; } } while (0)
    for (long i = 0; i < nx; i++)
        for (long j = 0; j < ny; j++)
            for (long k = 0; k < nz; k++) {
                long v = (i * ny + j) * nz + k;
                if (mark[v] & 2) PUSH(v, i, j, k);
                if ((mark[v] & 1) && best_d2[v] > final_d2) {
                    if (i > 0) PUSH(v - step[0], i - 1, j, k);
                    if (i < nx - 1) PUSH(v + step[0], i + 1, j, k);
                    if (j > 0) PUSH(v - step[1], i, j - 1, k);
                    if (j < ny - 1) PUSH(v + step[1], i, j + 1, k);
                    if (k > 0) PUSH(v - step[2], i, j, k - 1);
                    if (k < nz - 1) PUSH(v + step[2], i, j, k + 1);
                }
            }
    while (count > 0) {
        long e = queue[head];
        if (++head == n) head = 0;
        count--;
        long c[3] = {e >> 42, (e >> 21) & 0x1FFFFF, e & 0x1FFFFF};
        long y = (c[0] * ny + c[1]) * nz + c[2];
        mark[y] &= (unsigned char)~4;
        processed++;
        long t = best_tri[y];
        const double *r = rec + TREC * t;
        for (int ax = 0; ax < 3; ax++)
            for (int s = -1; s <= 1; s += 2) {
                long cc = c[ax] + s;
                if (cc < 0 || cc >= dims[ax]) continue;
                long x = y + s * step[ax];
                if (best_tri[x] == t || best_d2[x] <= final_d2) continue;
                long cx[3] = {c[0], c[1], c[2]};
                cx[ax] = cc;
                double p[3] = {origin[0] + cx[0] * h[0], origin[1] + cx[1] * h[1], origin[2] + cx[2] * h[2]};
                if (plane_d2(p, r) >= best_d2[x]) continue;
                double d2 = tri_d2(p, r);
                if (d2 < best_d2[x]) {
                    best_d2[x] = d2; best_tri[x] = t; mark[x] |= 2;
                    PUSH(x, cx[0], cx[1], cx[2]);
                }
            }
    }
#undef PUSH
#undef PACK
    for (long v = 0; v < n; v++)
        if (best_tri[v] < 0) return -1;
    return processed;
}

/* out (n) = -sqrt(best_d2) inside, +sqrt(best_d2) outside, for every voxel when all, else for the voxels whose value
 * changed (mark & 3) or whose inside differs from was; was then takes inside. */
void sdf_signed_update(long n, int all, const double *best_d2, const unsigned char *inside, unsigned char *was,
                       const unsigned char *mark, float *out) {
    for (long v = 0; v < n; v++) {
        if (!all && !(mark[v] & 3) && inside[v] == was[v]) continue;
        double d = sqrt(best_d2[v]);
        out[v] = (float)(inside[v] ? -d : d);
        was[v] = inside[v];
    }
}

/* The parity's change (incremental update): the crossings of the triangles ids (nids) of tri, i.e. the dropped ones
 * (the old table) or the added ones, flip inside (n) in every voxel above an odd count in its column (parity is a sum
 * mod 2 over triangles, so this equals the parity of the new table computed whole). counts (nx*ny*(nz+1)) and
 * touched (nx*ny) are zeroed by the caller and may be shared by several calls before the flip; flip with nids 0
 * applies what the calls counted. */
void sdf_parity_count(const double *tri, const long *ids, long nids, const double *origin, const double *h,
                      const long *shape, double jx, double jy, int *counts, unsigned char *touched) {
    for (long q = 0; q < nids; q++) cross_one(tri + 9 * ids[q], origin, h, shape, jx, jy, counts, NULL, touched);
}

void sdf_parity_flip(const long *shape, const int *counts, const unsigned char *touched, unsigned char *inside) {
    long nx = shape[0], ny = shape[1], nz = shape[2];
    for (long col = 0; col < nx * ny; col++) {
        if (!touched[col]) continue;
        int c = 0;
        for (long k = 0; k < nz; k++) {
            c += counts[col * (nz + 1) + k];
            inside[col * nz + k] ^= (unsigned char)(c & 1);
        }
    }
}

/* ---------------------------------------------------------------------------------------------------------------
 * The truncated SDF (issue 34; an encoder that reads the SDF clamped to +-cap): best_d2 starts at cap^2 (no triangle
 * nearer than the cap: best_tri -1) and only the triangles' bands of width cap are scored, which is exact there
 * (every triangle nearer than cap to a voxel has it in its band); nothing beyond is propagated. */

/* score voxel idx at p against triangle record r (index t): only_dirty and mark as band_one */
static inline void tscore(const double *p, long idx, const double *r, long t, int only_dirty, double *best_d2,
                          long *best_tri, unsigned char *mark) {
    if (only_dirty && !(mark[idx] & 1)) return;
    if (plane_d2(p, r) >= best_d2[idx]) return;
    double d2 = tri_d2_edges(p, r);
    if (d2 < best_d2[idx]) {
        best_d2[idx] = d2;
        best_tri[idx] = t;
        if (mark) mark[idx] |= 2;
    }
}

/* The projected triangle (px, py: counter-clockwise, edges ex, ey, offsets off as tband_one makes them): the indices
 * [*b0, *b1] along its second axis (origin oq, spacing hq) of the points inside it with its edges moved out (the
 * offsets) on the line where its first axis is x, within [*b0, *b1] as given; empty: *b0 > *b1. */
static void offset_span(const double *px, const double *py, const double *ex, const double *ey, const double *off,
                        double x, double oq, double hq, int *b0, int *b1) {
    double ylo = -INFINITY, yhi = INFINITY;
    for (int e = 0; e < 3; e++) { /* inside: ex (y - py) - ey (x - px) + off >= 0 */
        double c = -ey[e] * (x - px[e]) + off[e] - ex[e] * py[e];
        if (ex[e] > 0) ylo = fmax(ylo, -c / ex[e]);
        else if (ex[e] < 0) yhi = fmin(yhi, -c / ex[e]);
        else if (c < 0) ylo = INFINITY;
    }
    if (!(ylo <= yhi)) { *b0 = *b1 + 1; return; }
    if (ylo > -INFINITY) { double f = (ylo - oq) / hq - 1.0; if (f > *b0) *b0 = f > *b1 ? *b1 + 1 : (int)ceil(f); }
    if (yhi < INFINITY) { double f = (yhi - oq) / hq + 1.0; if (f < *b1) *b1 = f < *b0 ? *b0 - 1 : (int)floor(f); }
}

/* The band of one triangle for the truncated SDF. With trim, of the voxel box (the triangle's bounds grown by cap)
 * only the voxels that may lie within cap of the triangle are visited: those inside the triangle's projection across
 * the normal's largest component w with its edges moved out by cap (a point within cap of the triangle projects
 * within cap of its projection, which lies inside that), and within cap of its plane, each with a voxel to spare on
 * either side; the loops stay in memory order (k innermost). Every voxel left out would fail the plane test or score
 * cap^2 or more (best_d2 <= cap^2 everywhere), so the values are those of the whole box (trim 0), bit for bit. */
static void tband_one(const double *v, const double *r, long t, const double *origin, const double *h,
                      const long *shape, double cap, int only_dirty, int trim, double *best_d2, long *best_tri,
                      unsigned char *mark) {
    long ny = shape[1], nz = shape[2];
    int lo[3], hi[3];
    voxel_box(v, origin, h, shape, cap, lo, hi);
    const double *n = r + 9;
    int w = 2;
    if (fabs(n[0]) > fabs(n[w])) w = 0;
    if (fabs(n[1]) > fabs(n[w])) w = 1;
    if (!trim || n[w] == 0.0) { /* the whole box (a degenerate triangle: its edges) */
        for (int i = lo[0]; i <= hi[0]; i++)
            for (int j = lo[1]; j <= hi[1]; j++)
                for (int k = lo[2]; k <= hi[2]; k++) {
                    double p[3] = {origin[0] + i * h[0], origin[1] + j * h[1], origin[2] + k * h[2]};
                    tscore(p, ((long)i * ny + j) * nz + k, r, t, only_dirty, best_d2, best_tri, mark);
                }
        return;
    }
    int u = w == 0 ? 1 : 0, q = w == 2 ? 1 : 2; /* the projection's axes: u, then q (x, y / x, z / y, z) */
    double px[3] = {v[u], v[3 + u], v[6 + u]}, py[3] = {v[q], v[3 + q], v[6 + q]};
    if ((px[1] - px[0]) * (py[2] - py[0]) - (py[1] - py[0]) * (px[2] - px[0]) < 0) {
        double sx = px[1], sy = py[1];
        px[1] = px[2]; py[1] = py[2]; px[2] = sx; py[2] = sy;
    }
    double ex[3], ey[3], off[3];
    for (int e = 0; e < 3; e++) {
        int f = (e + 1) % 3;
        ex[e] = px[f] - px[e]; ey[e] = py[f] - py[e];
        off[e] = (cap * (1.0 + 1e-6) + 1e-9) * sqrt(ex[e] * ex[e] + ey[e] * ey[e]);
    }
    double capm = cap * (1.0 + 1e-6) + 1e-9, stepz = n[2] * h[2];
    for (int i = lo[0]; i <= hi[0]; i++) {
        double x = origin[0] + i * h[0];
        int j0 = lo[1], j1 = hi[1], ki0 = lo[2], ki1 = hi[2];
        if (w == 2) offset_span(px, py, ex, ey, off, x, origin[1], h[1], &j0, &j1);      /* (x, y): j per i */
        else if (w == 1) offset_span(px, py, ex, ey, off, x, origin[2], h[2], &ki0, &ki1); /* (x, z): k per i */
        for (int j = j0; j <= j1; j++) {
            double y = origin[1] + j * h[1];
            int k0 = ki0, k1 = ki1;
            if (w == 0) offset_span(px, py, ex, ey, off, y, origin[2], h[2], &k0, &k1); /* (y, z): k per j */
            double pa = n[0] * x + n[1] * y + n[2] * origin[2] - r[15]; /* signed plane distance at k: pa + stepz k */
            if (fabs(stepz) > 1e-12 * cap) {
                double ka = (-cap - pa) / stepz, kb = (cap - pa) / stepz;
                if (ka > kb) { double sw = ka; ka = kb; kb = sw; }
                if (ka > k1 + 1.0 || kb < k0 - 1.0) continue;
                int c0 = (int)floor(fmax(ka, k0 - 1.0)) - 1, c1 = (int)ceil(fmin(kb, k1 + 1.0)) + 1;
                if (c0 > k0) k0 = c0;
                if (c1 < k1) k1 = c1;
            } else if (fabs(pa) > capm) continue; /* the plane along the column: all of it too far */
            for (int k = k0; k <= k1; k++) {
                double p[3] = {x, y, origin[2] + k * h[2]};
                tscore(p, ((long)i * ny + j) * nz + k, r, t, only_dirty, best_d2, best_tri, mark);
            }
        }
    }
}

/* the truncated band of the triangles ids (nids) of the table (tri, rec): only_dirty and mark as sdf_band_ids
 * (mark may be NULL when only_dirty is 0); trim as tband_one (1; 0 visits the whole boxes, for the tests). */
void sdf_tband(const double *tri, const double *rec, const long *ids, long nids, const double *origin,
               const double *h, const long *shape, double cap, int only_dirty, int trim, double *best_d2,
               long *best_tri, unsigned char *mark) {
    for (long q = 0; q < nids; q++) {
        long t = ids[q];
        tband_one(tri + 9 * t, rec + TREC * t, t, origin, h, shape, cap, only_dirty, trim, best_d2, best_tri, mark);
    }
}

/* out (n) = -/+ min(sqrt(best_d2), cap) (inside / outside; cap exactly where no triangle is nearer), for every voxel
 * when all, else where the value changed (mark & 3) or inside differs from was; was then takes inside. */
void sdf_tsigned_update(long n, int all, double cap, const double *best_d2, const unsigned char *inside,
                        unsigned char *was, const unsigned char *mark, float *out) {
    double cap2 = cap * cap;
    float fcap = (float)cap;
    for (long v = 0; v < n; v++) {
        if (!all && !(mark[v] & 3) && inside[v] == was[v]) continue;
        float d = best_d2[v] >= cap2 ? fcap : (float)sqrt(best_d2[v]);
        if (d > fcap) d = fcap;
        out[v] = inside[v] ? -d : d;
        was[v] = inside[v];
    }
}

/* The triangles of tri (ntri, 9) whose voxel box grown by pad (the one their band visits) meets a block of cell^3
 * voxels that holds a voxel marked 1 (reset): their indices into ids_out (ntri), in order; returns how many. More
 * triangles than hold a reset voxel in their band, never fewer (sdf_incremental._touching in numpy, the same set).
 * blocks (the blocks' count, ceil(shape / cell) per axis) is scratch. */
long sdf_touching(const double *tri, long ntri, const double *origin, const double *h, const long *shape, double pad,
                  const unsigned char *mark, int cell, unsigned char *blocks, long *ids_out) {
    long nx = shape[0], ny = shape[1], nz = shape[2];
    long bx = (nx + cell - 1) / cell, by = (ny + cell - 1) / cell, bz = (nz + cell - 1) / cell;
    long any = 0;
    for (long b = 0; b < bx * by * bz; b++) blocks[b] = 0;
    for (long i = 0; i < nx; i++)
        for (long j = 0; j < ny; j++)
            for (long k = 0; k < nz; k++)
                if (mark[(i * ny + j) * nz + k] & 1) {
                    blocks[((i / cell) * by + j / cell) * bz + k / cell] = 1;
                    any = 1;
                }
    if (!any) return 0;
    long count = 0;
    for (long t = 0; t < ntri; t++) {
        int lo[3], hi[3];
        voxel_box(tri + 9 * t, origin, h, shape, pad, lo, hi);
        if (hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]) continue;
        int found = 0;
        for (long i = lo[0] / cell; i <= hi[0] / cell && !found; i++)
            for (long j = lo[1] / cell; j <= hi[1] / cell && !found; j++)
                for (long k = lo[2] / cell; k <= hi[2] / cell; k++)
                    if (blocks[(i * by + j) * bz + k]) { found = 1; break; }
        if (found) ids_out[count++] = t;
    }
    return count;
}
