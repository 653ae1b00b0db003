/* Oriented slabs of the heightfield pyramid's nodes (hf_slabs): for every
 * node a unit normal n and the range [lo, hi] of n . x over its triangles'
 * vertices x, in the local frame.
 *
 * The pyramid's depth ranges bound a node along the view axis only: a node
 * of a floor seen at a grazing angle spans a wide depth range, and every
 * ray over that floor passes its test down to the leaves near its path. A
 * slab along the surface's own normal is as thin as the surface is flat,
 * so a ray leaving a floor or a wall (a dome's sky rays above all, which
 * cross the whole screen) is cut at the first node it rises out of.
 *
 * The normal of a node is the principal axis of an area weighted normal
 * tensor sum(|c| u u^T), u = c / |c|, c the cross product of two edges,
 * over a sample of each leaf's triangles: orientation-free (the back faces
 * of a completed surface and its front agree), and the tensors of four
 * children add up to their parent's. Leaves bound their vertices exactly; a parent bounds each
 * child's geometry from the child's slab and box:
 *
 *     n_p . x = n_c . x + (n_p - n_c) . x,
 *
 * the first term in the child's [lo, hi], the second over the child's box
 * (small when the normals agree: a flat region's bound stays exact), met
 * with the plain bound of n_p over the box. Every bound holds the true
 * range; the caller's pad covers the rounding of these sums. */
#include "native.h"

/* Triangles of a leaf its axis is taken from. */
#define AXIS_SAMPLES 6

static inline double dmin(double a, double b) { return b < a ? b : a; }
static inline double dmax(double a, double b) { return b > a ? b : a; }

/* Unit principal axis of the symmetric tensor m (xx, xy, xz, yy, yz, zz)
 * into n; zero if m is. Power iteration from the column of the largest
 * diagonal term: that column is not orthogonal to the principal axis
 * (m is positive semidefinite), and a flat region's rank-one tensor gives
 * its normal after one step. Any unit vector is a valid slab axis, so an
 * axis not converged (a curved node's) only loosens the bound. */
static void principal_axis(const double *m, double *n)
{
    const double a[3][3] = {{m[0], m[1], m[2]},
                            {m[1], m[3], m[4]},
                            {m[2], m[4], m[5]}};
    int c = 0;
    if (m[3] > a[c][c])
        c = 1;
    if (m[5] > a[c][c])
        c = 2;
    double x[3] = {a[0][c], a[1][c], a[2][c]};
    double len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    if (!(len > 0.0) || !isfinite(len)) {
        n[0] = n[1] = n[2] = 0.0;
        return;
    }
    for (int it = 0; it < 8; it++) {
        double y[3];
        for (int i = 0; i < 3; i++)
            y[i] = (a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2]) / len;
        double ylen = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
        if (!(ylen > 0.0) || !isfinite(ylen))
            break;
        /* A fixed point, bit for bit (a flat region's after a step or
         * two): every further step would give it again */
        const int same = y[0] == x[0] && y[1] == x[1] && y[2] == x[2] &&
                         ylen == len;
        len = ylen;
        x[0] = y[0];
        x[1] = y[1];
        x[2] = y[2];
        if (same)
            break;
    }
    len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    n[0] = x[0] / len;
    n[1] = x[1] / len;
    n[2] = x[2] / len;
}

/* Range of n . x over the box (lo, hi corners). */
static inline void box_range(const double *n, const double *box, double *lo,
                             double *hi)
{
    double c = 0.0, r = 0.0;
    for (int i = 0; i < 3; i++) {
        c += n[i] * 0.5 * (box[i] + box[3 + i]);
        r += fabs(n[i]) * 0.5 * (box[3 + i] - box[i]);
    }
    *lo = c - r;
    *hi = c + r;
}

/* hf_slabs(v, faces, start, items, off, dims, spad, sl): sl (nodes, 5) =
 * (nx, ny, nz, lo, hi) of every pyramid node, lo and hi widened by spad;
 * a node without a triangle of non-zero area gets n = 0, lo = -inf,
 * hi = +inf (its slab cuts nothing). Like the queries, it trusts the
 * indices of faces and items (hf_count checked them, hf_fill listed them). */
PyObject *k_hf_slabs(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_slabs";
    PyObject *ob[7];
    double spad;
    Arr a[7] = {0};
    PyObject *ret = NULL;
    double *ten = NULL, *box = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOdO:hf_slabs", &ob[0], &ob[1], &ob[2],
                          &ob[3], &ob[4], &ob[5], &spad, &ob[6]))
        return NULL;
    const Py_ssize_t s3[] = {ANY, 3}, s1[] = {ANY}, sd[] = {ANY, 2};
    const Py_ssize_t s5[] = {ANY, 5};
    if (arr_get(ob[0], fn, "v", E_F32, 0, 2, s3, &a[0]) < 0 ||
        arr_get(ob[1], fn, "faces", E_I32, 0, 2, s3, &a[1]) < 0 ||
        arr_get(ob[2], fn, "start", E_I64, 0, 1, s1, &a[2]) < 0 ||
        arr_get(ob[3], fn, "items", E_I32, 0, 1, s1, &a[3]) < 0 ||
        arr_get(ob[4], fn, "off", E_I64, 0, 1, s1, &a[4]) < 0 ||
        arr_get(ob[5], fn, "dims", E_I64, 0, 2, sd, &a[5]) < 0 ||
        arr_get(ob[6], fn, "sl", E_F64, 1, 2, s5, &a[6]) < 0 ||
        arr_dim(&a[5], fn, "dims", 0, LEN(a[4], 0)) < 0)
        goto done;
    const float *v = DATA(a[0], float);
    const int32_t *faces = DATA(a[1], int32_t), *items = DATA(a[3], int32_t);
    const int64_t *start = DATA(a[2], int64_t), *off = DATA(a[4], int64_t);
    const int64_t *dims = DATA(a[5], int64_t);
    double *sl = DATA(a[6], double);
    const Py_ssize_t nl = LEN(a[4], 0), nit = LEN(a[3], 0);
    if (nl < 1 || off[0] != 0) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent grid arrays", fn);
        goto done;
    }
    const int64_t ncell = dims[0] * dims[1];
    const int64_t total = off[nl - 1] + dims[2 * nl - 2] * dims[2 * nl - 1];
    if (LEN(a[2], 0) != ncell + 1 || LEN(a[6], 0) < total ||
        start[ncell] != nit) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent grid arrays", fn);
        goto done;
    }
    ten = PyMem_RawMalloc((size_t)total * 6 * sizeof(double));
    box = PyMem_RawMalloc((size_t)total * 6 * sizeof(double));
    if (ten == NULL || box == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(dynamic, 256) if (ncell > PAR_MIN)
    for (int64_t k = 0; k < ncell; k++) {
        double *m = ten + 6 * k, *b = box + 6 * k, *q = sl + 5 * k;
        for (int i = 0; i < 6; i++)
            m[i] = 0.0;
        b[0] = b[1] = b[2] = INFINITY;
        b[3] = b[4] = b[5] = -INFINITY;
        /* The axis from a sample of the leaf's triangles, spread over its
         * list (any axis gives a valid slab; a leaf's triangles are a
         * pixel's patch, whose normals a few of them tell): the pass over
         * all of them is left to the bounds */
        const int64_t e0 = start[k], ne = start[k + 1] - e0;
        const int64_t stride = ne > AXIS_SAMPLES ? ne / AXIS_SAMPLES : 1;
        for (int64_t e = e0; e < e0 + ne; e += stride) {
            const int32_t *f = faces + 3 * (Py_ssize_t)items[e];
            const float *p0 = v + 3 * (Py_ssize_t)f[0];
            const float *p1 = v + 3 * (Py_ssize_t)f[1];
            const float *p2 = v + 3 * (Py_ssize_t)f[2];
            double e1[3], e2[3];
            for (int i = 0; i < 3; i++) {
                e1[i] = (double)p1[i] - p0[i];
                e2[i] = (double)p2[i] - p0[i];
            }
            double cx = e1[1] * e2[2] - e1[2] * e2[1];
            double cy = e1[2] * e2[0] - e1[0] * e2[2];
            double cz = e1[0] * e2[1] - e1[1] * e2[0];
            double len = sqrt(cx * cx + cy * cy + cz * cz);
            if (!(len > 0.0) || !isfinite(len))
                continue;
            m[0] += cx * cx / len;
            m[1] += cx * cy / len;
            m[2] += cx * cz / len;
            m[3] += cy * cy / len;
            m[4] += cy * cz / len;
            m[5] += cz * cz / len;
        }
        principal_axis(m, q);
        double lo = INFINITY, hi = -INFINITY;
        for (int64_t e = e0; e < e0 + ne; e++) {
            const int32_t *f = faces + 3 * (Py_ssize_t)items[e];
            for (int c = 0; c < 3; c++) {
                const float *x = v + 3 * (Py_ssize_t)f[c];
                for (int i = 0; i < 3; i++) {
                    b[i] = dmin(b[i], x[i]);
                    b[3 + i] = dmax(b[3 + i], x[i]);
                }
                double t = q[0] * x[0] + q[1] * x[1] + q[2] * x[2];
                lo = dmin(lo, t);
                hi = dmax(hi, t);
            }
        }
        const int none = q[0] == 0.0 && q[1] == 0.0 && q[2] == 0.0;
        q[3] = none ? -INFINITY : lo;
        q[4] = none ? INFINITY : hi;
    }
    for (Py_ssize_t lev = 1; lev < nl; lev++) {
        const int64_t o0 = off[lev - 1], w0 = dims[2 * lev - 2],
                      h0 = dims[2 * lev - 1];
        const int64_t o1 = off[lev], w1 = dims[2 * lev], h1 = dims[2 * lev + 1];
#pragma omp parallel for schedule(static) if (w1 * h1 > PAR_MIN)
        for (int64_t k = 0; k < w1 * h1; k++) {
            const int64_t iy = k / w1, ix = k % w1, kp = o1 + k;
            double *m = ten + 6 * kp, *b = box + 6 * kp, *q = sl + 5 * kp;
            int64_t kids[4];
            int nk = 0;
            for (int i = 0; i < 6; i++)
                m[i] = 0.0;
            b[0] = b[1] = b[2] = INFINITY;
            b[3] = b[4] = b[5] = -INFINITY;
            for (int dy = 0; dy < 2; dy++)
                for (int dx = 0; dx < 2; dx++) {
                    const int64_t y = 2 * iy + dy, x = 2 * ix + dx;
                    if (y >= h0 || x >= w0)
                        continue;
                    const int64_t kc = o0 + y * w0 + x;
                    const double *bc = box + 6 * kc, *mc = ten + 6 * kc;
                    if (!(bc[0] <= bc[3]))
                        continue; /* no vertex below */
                    kids[nk++] = kc;
                    for (int i = 0; i < 6; i++)
                        m[i] += mc[i];
                    for (int i = 0; i < 3; i++) {
                        b[i] = dmin(b[i], bc[i]);
                        b[3 + i] = dmax(b[3 + i], bc[3 + i]);
                    }
                }
            principal_axis(m, q);
            if (q[0] == 0.0 && q[1] == 0.0 && q[2] == 0.0) {
                q[3] = -INFINITY;
                q[4] = INFINITY;
                continue;
            }
            double lo = INFINITY, hi = -INFINITY;
            for (int c = 0; c < nk; c++) {
                const double *bc = box + 6 * kids[c], *qc = sl + 5 * kids[c];
                double blo, bhi;
                box_range(q, bc, &blo, &bhi);
                if (isfinite(qc[3]) && isfinite(qc[4])) {
                    const double sgn = qc[0] * q[0] + qc[1] * q[1] +
                                               qc[2] * q[2] < 0.0
                                           ? -1.0
                                           : 1.0;
                    const double clo = sgn > 0.0 ? qc[3] : -qc[4];
                    const double chi = sgn > 0.0 ? qc[4] : -qc[3];
                    double dn[3], dlo, dhi;
                    for (int i = 0; i < 3; i++)
                        dn[i] = q[i] - sgn * qc[i];
                    box_range(dn, bc, &dlo, &dhi);
                    blo = dmax(blo, clo + dlo);
                    bhi = dmin(bhi, chi + dhi);
                }
                lo = dmin(lo, blo);
                hi = dmax(hi, bhi);
            }
            q[3] = lo;
            q[4] = hi;
        }
    }
    for (int64_t k = 0; k < total; k++) {
        sl[5 * k + 3] -= spad;
        sl[5 * k + 4] += spad;
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    PyMem_RawFree(ten);
    PyMem_RawFree(box);
    arr_release(a, 7);
    return ret;
}
