/* Shape-matching iterations of simulation/sim/shape_matching.py (run_numpy), the same arithmetic in C.
 *
 * Built on first use by simulation/sim/native.py (cc -O3 -march=native -ffp-contract=off -fPIC -shared).
 * Layout: clusters in compressed rows, member j of cluster c at j in [off[c], off[c + 1]), particle idx[j],
 * weight w[j], rest offset q[3 j .. 3 j + 2]; x, v: (n, 3) row-major; quat: (k, 4) x, y, z, w.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

static void quat_matrix(const double *q, double *r) {
    double x = q[0], y = q[1], z = q[2], w = q[3];
    r[0] = 1 - 2 * (y * y + z * z); r[1] = 2 * (x * y - z * w);     r[2] = 2 * (x * z + y * w);
    r[3] = 2 * (x * y + z * w);     r[4] = 1 - 2 * (x * x + z * z); r[5] = 2 * (y * z - x * w);
    r[6] = 2 * (x * z - y * w);     r[7] = 2 * (y * z + x * w);     r[8] = 1 - 2 * (x * x + y * y);
}

/* Mueller et al. 2016: turn q towards the rotational part of a (3x3 row-major), a fixed number of times. */
static void polar(const double *a, double *q, int iterations, double eps) {
    double r[9];
    for (int it = 0; it < iterations; ++it) {
        quat_matrix(q, r);
        double ox = 0, oy = 0, oz = 0, dot = 0;
        for (int c = 0; c < 3; ++c) {
            double rx = r[c], ry = r[3 + c], rz = r[6 + c];
            double ax = a[c], ay = a[3 + c], az = a[6 + c];
            ox += ry * az - rz * ay;
            oy += rz * ax - rx * az;
            oz += rx * ay - ry * ax;
        }
        for (int c = 0; c < 9; ++c) dot += r[c] * a[c];
        double inv = 1.0 / (fabs(dot) + eps);
        ox *= inv; oy *= inv; oz *= inv;
        double angle = sqrt(ox * ox + oy * oy + oz * oz);
        double s = angle > 1e-300 ? sin(0.5 * angle) / angle : 0.5;
        double dx = ox * s, dy = oy * s, dz = oz * s, dw = cos(0.5 * angle);
        double x = q[0], y = q[1], z = q[2], w = q[3];
        double nx = dw * x + dx * w + dy * z - dz * y;
        double ny = dw * y - dx * z + dy * w + dz * x;
        double nz = dw * z + dx * y - dy * x + dz * w;
        double nw = dw * w - dx * x - dy * y - dz * z;
        double norm = sqrt(nx * nx + ny * ny + nz * nz + nw * nw);
        q[0] = nx / norm; q[1] = ny / norm; q[2] = nz / norm; q[3] = nw / norm;
    }
}

/* iterations PBD steps in place (Gauss-Seidel over the clusters in order); speeds[it]: the largest particle
 * speed of step it. Returns 0, or -1 when out of memory (nothing changed then). */
int sm_run(long n, double *restrict x, double *restrict v, const double *restrict free_, long k,
           const long *restrict off, const long *restrict idx, const double *restrict w,
           const double *restrict share, const double *restrict q, const double *restrict inv_inertia,
           double *restrict quat,
           int iterations, double dt, const double *gravity, double stiffness, double damping,
           int polar_iterations, double eps, double *speeds) {
    double *restrict p = malloc(sizeof(double) * 3 * (size_t)(n > 0 ? n : 1));
    if (p == NULL) return -1;
    double dv[3] = {gravity[0] * dt, gravity[1] * dt, gravity[2] * dt};
    double inv_dt = 1.0 / dt;
    for (int it = 0; it < iterations; ++it) {
        for (long i = 0; i < n; ++i) {
            for (int d = 0; d < 3; ++d) {
                v[3 * i + d] += dv[d] * free_[i];
                p[3 * i + d] = x[3 * i + d] + v[3 * i + d] * dt;
            }
        }
        for (long c = 0; c < k; ++c) {
            long j0 = off[c], j1 = off[c + 1];
            double ws = 0, cx = 0, cy = 0, cz = 0;
            for (long j = j0; j < j1; ++j) {
                const double *pj = p + 3 * idx[j];
                ws += w[j];
                cx += w[j] * pj[0]; cy += w[j] * pj[1]; cz += w[j] * pj[2];
            }
            cx /= ws; cy /= ws; cz /= ws;
            double a[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
            for (long j = j0; j < j1; ++j) {
                const double *pj = p + 3 * idx[j];
                const double *qj = q + 3 * j;
                double d0 = w[j] * (pj[0] - cx), d1 = w[j] * (pj[1] - cy), d2 = w[j] * (pj[2] - cz);
                a[0] += d0 * qj[0]; a[1] += d0 * qj[1]; a[2] += d0 * qj[2];
                a[3] += d1 * qj[0]; a[4] += d1 * qj[1]; a[5] += d1 * qj[2];
                a[6] += d2 * qj[0]; a[7] += d2 * qj[1]; a[8] += d2 * qj[2];
            }
            for (int e = 0; e < 9; ++e) a[e] *= inv_inertia[c];
            polar(a, quat + 4 * c, polar_iterations, eps);
            double r[9];
            quat_matrix(quat + 4 * c, r);
            const double r0 = r[0], r1 = r[1], r2 = r[2], r3 = r[3], r4 = r[4], r5 = r[5];
            const double r6 = r[6], r7 = r[7], r8 = r[8];
            for (long j = j0; j < j1; ++j) {
                double *pj = p + 3 * idx[j];
                const double *qj = q + 3 * j;
                double f = stiffness * share[j];
                double gx = (r0 * qj[0] + r1 * qj[1] + r2 * qj[2]) + cx;
                double gy = (r3 * qj[0] + r4 * qj[1] + r5 * qj[2]) + cy;
                double gz = (r6 * qj[0] + r7 * qj[1] + r8 * qj[2]) + cz;
                pj[0] += f * (gx - pj[0]);
                pj[1] += f * (gy - pj[1]);
                pj[2] += f * (gz - pj[2]);
            }
        }
        double top = 0;
        for (long i = 0; i < n; ++i) {
            double s2 = 0;
            for (int d = 0; d < 3; ++d) {
                double vd = (p[3 * i + d] - x[3 * i + d]) * inv_dt;
                s2 += vd * vd;
                v[3 * i + d] = vd * (1.0 - damping);
                x[3 * i + d] = p[3 * i + d];
            }
            if (s2 > top) top = s2;
        }
        speeds[it] = sqrt(top);
    }
    free(p);
    return 0;
}
