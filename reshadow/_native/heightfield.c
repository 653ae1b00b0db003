/* Build and traversal of reshadow.shadows.ray._heightfield: triangles of a
 * mesh binned in its camera's screen grid, a min-max depth pyramid, exact
 * float64 watertight ray-triangle tests.
 *
 * Conventions shared by every kernel:
 *
 * - P (4, 4) maps a local-frame point p to (hx, hy, hw, f) = P[:3].T @ p +
 *   P[3]: hx / hw and hy / hw are pixel coordinates of the caster's camera,
 *   hw > 0 in front of it, and f is an affine depth (hw itself under
 *   perspective). Along a ray every row is affine in the ray parameter t, so
 *   "the ray is inside a screen box" and "its depth is in a range" are
 *   linear conditions on t, solved exactly (no interpolation of depth in
 *   screen space).
 * - The screen grid's leaf cells are cell x cell pixels starting at pixel
 *   (gx, gy); level k of the pyramid groups 2^k x 2^k leaves. off[k] is the
 *   level's first node, dims[k] = (width, height).
 * - Work on triangles is split in chunks of contiguous ids (counts (chunks,
 *   cells) and the per-chunk depth ranges): every cell lists its triangles
 *   in increasing id and every range is an exact min / max, whatever the
 *   thread count. */
#include "native.h"

#include <float.h>

/* The pyramid has at most this many levels: a grid of 2^62 cells a side. */
#define MAX_LEVELS 64

/* Traversal stack: at most 4 children pushed per level. */
#define STACK (4 * MAX_LEVELS + 4)

static inline double dmin(double a, double b) { return b < a ? b : a; }
static inline double dmax(double a, double b) { return b > a ? b : a; }

/* hf_project(v, P, pf, stats): pf[i] = (px, py, f) of every vertex
 * (float32 rows (V, 3), read exactly into float64: the rounding Embree's
 * storage applies, without a float64 copy of the mesh), one row a vertex so
 * that the binning reads a vertex in one cache line. stats (12,) = px min, max,
 * py min, max, f min, max, then the vertices' box: min x, y, z, max x, y,
 * z. Returns False if a vertex is not in front (hw <= 0) or not finite. */
PyObject *k_hf_project(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_project";
    PyObject *ob[4];
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOO:hf_project", &ob[0], &ob[1], &ob[2],
                          &ob[3]))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3}, s44[] = {4, 4}, s12[] = {12};
    if (arr_get(ob[0], fn, "v", E_F32, 0, 2, sv, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn[] = {n, 3};
    if (arr_get(ob[1], fn, "P", E_F64, 0, 2, s44, &a[1]) < 0 ||
        arr_get(ob[2], fn, "pf", E_F64, 1, 2, sn, &a[2]) < 0 ||
        arr_get(ob[3], fn, "stats", E_F64, 1, 1, s12, &a[3]) < 0)
        goto done;
    const float *v = DATA(a[0], float);
    const double *P = DATA(a[1], double);
    double *pf = DATA(a[2], double), *st = DATA(a[3], double);
    int bad = 0;
    double acc[12];
    for (int m = 0; m < 12; m += 2) {
        acc[m] = INFINITY;
        acc[m + 1] = -INFINITY;
    }
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel if (n > PAR_MIN)
    {
        /* Per-thread min / max, merged after: exact, so the same whatever
         * the thread count */
        double loc[12];
        int lbad = 0;
        for (int m = 0; m < 12; m += 2) {
            loc[m] = INFINITY;
            loc[m + 1] = -INFINITY;
        }
#pragma omp for schedule(static)
        for (Py_ssize_t i = 0; i < n; i++) {
            double x = v[3 * i], y = v[3 * i + 1], z = v[3 * i + 2];
            double hx = x * P[0] + y * P[4] + z * P[8] + P[12];
            double hy = x * P[1] + y * P[5] + z * P[9] + P[13];
            double hw = x * P[2] + y * P[6] + z * P[10] + P[14];
            double fi = x * P[3] + y * P[7] + z * P[11] + P[15];
            pf[3 * i + 2] = fi;
            /* !(hw > 0) also catches NaN */
            if (!(hw > 0.0) || !isfinite(hx + hy + fi)) {
                lbad = 1;
                pf[3 * i] = pf[3 * i + 1] = 0.0;
                continue;
            }
            double qx = hx / hw, qy = hy / hw;
            pf[3 * i] = qx;
            pf[3 * i + 1] = qy;
            double q[6] = {qx, qy, fi, x, y, z};
            for (int m = 0; m < 6; m++) {
                loc[2 * m] = dmin(loc[2 * m], q[m]);
                loc[2 * m + 1] = dmax(loc[2 * m + 1], q[m]);
            }
        }
#pragma omp critical(hf_project)
        {
            bad |= lbad;
            for (int m = 0; m < 12; m += 2) {
                acc[m] = dmin(acc[m], loc[m]);
                acc[m + 1] = dmax(acc[m + 1], loc[m + 1]);
            }
        }
    }
    Py_END_ALLOW_THREADS
    /* stats order: px, py, f (min, max), then box min xyz, max xyz */
    for (int m = 0; m < 6; m++)
        st[m] = acc[m];
    for (int k = 0; k < 3; k++) {
        st[6 + k] = acc[6 + 2 * k];
        st[9 + k] = acc[7 + 2 * k];
    }
    ret = PyBool_FromLong(!bad);
done:
    arr_release(a, 4);
    return ret;
}

/* nextafterf(r, dir * INFINITY) of a non-NaN r, inline: the neighbour in
 * the float32 bit pattern's order (one step toward zero or away from it;
 * from a zero, the smallest subnormal of the sign of dir) */
static inline float f32_next(float r, int dir)
{
    uint32_t u;
    memcpy(&u, &r, sizeof u);
    if (isinf(r) && (r > 0.0f) == (dir > 0))
        return r; /* nothing lies past an infinity */
    if (r == 0.0f)
        u = dir > 0 ? 0x00000001u : 0x80000001u;
    else if ((r > 0.0f) == (dir > 0))
        u += 1; /* away from zero (to the infinity past the largest) */
    else
        u -= 1; /* toward zero (from an infinity, the largest finite) */
    memcpy(&r, &u, sizeof r);
    return r;
}

/* float32 at or below x (at or above for f32_up): the per-chunk depth
 * ranges are kept in float32, half the memory, and rounded outwards so that
 * they still bound every vertex. */
static inline float f32_down(double x)
{
    float r = (float)x;
    return (double)r > x ? f32_next(r, -1) : r;
}

static inline float f32_up(double x)
{
    float r = (float)x;
    return (double)r < x ? f32_next(r, 1) : r;
}

/* The binning of one triangle: the grid and its rule, shared by hf_count
 * and hf_fill, which recompute it rather than keep it (two passes over the
 * faces and projections cost less than writing and reading back 24 bytes
 * a triangle of fresh memory). */
typedef struct {
    const int32_t *faces;
    const double *pf;
    Py_ssize_t nv, gw, gh;
    /* inv: 1 / cell where that is exact (cell a power of two: x * inv is
     * then x / cell bit for bit), else 0 */
    double gx, gy, cell, inv, slack, fpad;
} Bins;

/* floor and ceil of a finite x well inside the integers' range (every
 * projected vertex of a grid that passed MAX_GRID_FRAMES), as integers:
 * the same values as floor() and ceil(), without their calls */
static inline Py_ssize_t ifloor(double x)
{
    const Py_ssize_t i = (Py_ssize_t)x;
    return i - (x < (double)i);
}

static inline Py_ssize_t iceil(double x)
{
    const Py_ssize_t i = (Py_ssize_t)x;
    return i + (x > (double)i);
}

/* (x - origin) in cells: by the exact inverse where there is one */
static inline double in_cells(const Bins *g, double x, double origin)
{
    return g->inv != 0.0 ? (x - origin) * g->inv : (x - origin) / g->cell;
}

/* Triangle j's cells x0..x1, y0..y1 (inclusive, clamped to the grid) and
 * the range lo..hi of f over it; 0 if a vertex index is out of range. */
static inline int tri_bins(const Bins *g, Py_ssize_t j, Py_ssize_t *x0,
                           Py_ssize_t *x1, Py_ssize_t *y0, Py_ssize_t *y1,
                           float *lo, float *hi)
{
    const int64_t ia = g->faces[3 * j], ib = g->faces[3 * j + 1],
                  ic = g->faces[3 * j + 2];
    const Py_ssize_t nv = g->nv;
    if (ia < 0 || ia >= nv || ib < 0 || ib >= nv || ic < 0 || ic >= nv)
        return 0;
    const double *pa = g->pf + 3 * ia, *pb = g->pf + 3 * ib,
                 *pc = g->pf + 3 * ic;
    /* The cells whose closed boxes cover the projected box shrunk by
     * slack: from the one holding its low end to the last one starting
     * below its high end (a box ending on a cell side stays out of the
     * next cell). The reconstruction's corner vertices are depth-weighted
     * means of pixel centres: they land a hair off the pixel corners,
     * which are the cells' sides, and without the slack about 40 % of its
     * triangles would be listed in a second cell for that hair. Every
     * point of the box lies within slack of a listed cell (a box narrower
     * than 2 slack: of the cell holding its low end plus slack), inside
     * the pad, which is more than slack plus any rounding, that widens
     * every cell's box in the traversal: a ray still visits a listed cell
     * wherever it meets the triangle, and the cell's depth range holds the
     * triangle's. */
    const double xmin = dmin(pa[0], dmin(pb[0], pc[0])) + g->slack;
    const double xmax = dmax(pa[0], dmax(pb[0], pc[0])) - g->slack;
    const double ymin = dmin(pa[1], dmin(pb[1], pc[1])) + g->slack;
    const double ymax = dmax(pa[1], dmax(pb[1], pc[1])) - g->slack;
    Py_ssize_t a0 = ifloor(in_cells(g, xmin, g->gx));
    Py_ssize_t a1 = iceil(in_cells(g, xmax, g->gx)) - 1;
    Py_ssize_t b0 = ifloor(in_cells(g, ymin, g->gy));
    Py_ssize_t b1 = iceil(in_cells(g, ymax, g->gy)) - 1;
    a1 = a1 < a0 ? a0 : a1;
    b1 = b1 < b0 ? b0 : b1;
    a0 = a0 < 0 ? 0 : a0;
    b0 = b0 < 0 ? 0 : b0;
    a1 = a1 > g->gw - 1 ? g->gw - 1 : a1;
    b1 = b1 > g->gh - 1 ? g->gh - 1 : b1;
    *x0 = a0;
    *x1 = a1;
    *y0 = b0;
    *y1 = b1;
    /* The triangle's depth (affine) lies between its vertices'; fpad
     * covers the rounding of a ray's depth where it meets it
     * (_constants.HEIGHTFIELD_PAD_REL) */
    *lo = f32_down(dmin(pa[2], dmin(pb[2], pc[2])) - g->fpad);
    *hi = f32_up(dmax(pa[2], dmax(pb[2], pc[2])) + g->fpad);
    return 1;
}

/* Parse the binning's arguments (faces, pf, gx, gy, cell, gw, gh, slack,
 * fpad) into *g, the arrays into a[0..1]. */
static int get_bins(const char *fn, PyObject **ob, double gx, double gy,
                    double cell, Py_ssize_t gw, Py_ssize_t gh, double slack,
                    double fpad, Arr *a, Bins *g)
{
    const Py_ssize_t s3[] = {ANY, 3};
    if (arr_get(ob[0], fn, "faces", E_I32, 0, 2, s3, &a[0]) < 0 ||
        arr_get(ob[1], fn, "pf", E_F64, 0, 2, s3, &a[1]) < 0)
        return -1;
    g->faces = DATA(a[0], int32_t);
    g->pf = DATA(a[1], double);
    g->nv = LEN(a[1], 0);
    g->gw = gw;
    g->gh = gh;
    g->gx = gx;
    g->gy = gy;
    g->cell = cell;
    int ex;
    g->inv = (cell > 0.0 && frexp(cell, &ex) == 0.5) ? 1.0 / cell : 0.0;
    g->slack = slack;
    g->fpad = fpad;
    return 0;
}

/* hf_count(faces, pf, gx, gy, cell, gw, gh, slack, fpad, counts,
 * cmin, cmax): one pass over the triangles, each binned in the leaf cells
 * (clamped to the gw x gh grid) that cover its projected box shrunk by
 * slack pixels on every side (the traversal's pad, more than slack,
 * reaches the rest; tri_bins) with the range of f over its vertices
 * widened by fpad (float32, rounded outwards): counts[c, k] = the
 * triangles of chunk c binned in cell k (counts zeroed by the caller);
 * cmin, cmax[c, k] = the union of those triangles' ranges (empty: +inf,
 * -inf). */
PyObject *k_hf_count(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_count";
    PyObject *ob[5];
    double gx, gy, cell, slack, fpad;
    Py_ssize_t gw, gh;
    Arr a[5] = {0};
    Bins g;
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOdddnnddOOO:hf_count", &ob[0], &ob[1],
                          &gx, &gy, &cell, &gw, &gh, &slack, &fpad, &ob[2],
                          &ob[3], &ob[4]))
        return NULL;
    if (get_bins(fn, ob, gx, gy, cell, gw, gh, slack, fpad, a, &g) < 0)
        goto done;
    const Py_ssize_t sc[] = {ANY, gw * gh};
    if (arr_get(ob[2], fn, "counts", E_I32, 1, 2, sc, &a[2]) < 0)
        goto done;
    const Py_ssize_t sr[] = {LEN(a[2], 0), gw * gh};
    if (arr_get(ob[3], fn, "cmin", E_F32, 1, 2, sr, &a[3]) < 0 ||
        arr_get(ob[4], fn, "cmax", E_F32, 1, 2, sr, &a[4]) < 0)
        goto done;
    int32_t *counts = DATA(a[2], int32_t);
    float *cmin = DATA(a[3], float), *cmax = DATA(a[4], float);
    const Py_ssize_t nf = LEN(a[0], 0);
    const Py_ssize_t nc = LEN(a[2], 0), ncell = gw * gh;
    const Py_ssize_t per = nc > 0 ? (nf + nc - 1) / nc : 0;
    int oob = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) reduction(| : oob) if (nf > PAR_MIN)
    for (Py_ssize_t c = 0; c < nc; c++) {
        int32_t *cnt = counts + c * ncell;
        float *mn = cmin + c * ncell, *mx = cmax + c * ncell;
        for (Py_ssize_t k = 0; k < ncell; k++) {
            mn[k] = INFINITY;
            mx[k] = -INFINITY;
        }
        Py_ssize_t j1 = (c + 1) * per < nf ? (c + 1) * per : nf;
        for (Py_ssize_t j = c * per; j < j1; j++) {
            Py_ssize_t x0, x1, y0, y1;
            float lo, hi;
            if (!tri_bins(&g, j, &x0, &x1, &y0, &y1, &lo, &hi)) {
                oob = 1;
                continue;
            }
            for (Py_ssize_t yy = y0; yy <= y1; yy++) {
                for (Py_ssize_t xx = x0; xx <= x1; xx++) {
                    Py_ssize_t k = yy * gw + xx;
                    cnt[k]++;
                    mn[k] = lo < mn[k] ? lo : mn[k];
                    mx[k] = hi > mx[k] ? hi : mx[k];
                }
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (oob) {
        index_error(fn, "faces");
        goto done;
    }
    RETURN_NONE(ret);
done:
    arr_release(a, 5);
    return ret;
}

/* hf_fill(faces, pf, gx, gy, cell, gw, gh, slack, fpad, counts,
 * cmin, cmax, start, items, irng, fmin, fmax): the CSR fill of hf_count's
 * bins (the same arguments, the same chunks): counts (chunks, cells)
 * becomes each chunk's write cursor (chunk c writes cell k's entries after
 * those of chunks < c: increasing ids in every cell), irng[e] = the depth
 * range of triangle items[e] (beside the entry), and leaf cell k's depth
 * range fmin[k], fmax[k] = the chunks' ranges merged (empty: +inf, -inf).
 * Every vertex index was checked by hf_count. */
PyObject *k_hf_fill(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_fill";
    PyObject *ob[10];
    double gx, gy, cell, slack, fpad;
    Py_ssize_t gw, gh;
    Arr a[10] = {0};
    Bins g;
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOdddnnddOOOOOOOO:hf_fill", &ob[0], &ob[1],
                          &gx, &gy, &cell, &gw, &gh, &slack, &fpad, &ob[2],
                          &ob[3], &ob[4], &ob[5], &ob[6], &ob[7], &ob[8],
                          &ob[9]))
        return NULL;
    if (get_bins(fn, ob, gx, gy, cell, gw, gh, slack, fpad, a, &g) < 0)
        goto done;
    const Py_ssize_t s1[] = {ANY}, sc[] = {ANY, gw * gh};
    if (arr_get(ob[2], fn, "counts", E_I32, 1, 2, sc, &a[2]) < 0)
        goto done;
    const Py_ssize_t nf = LEN(a[0], 0), nc = LEN(a[2], 0);
    const Py_ssize_t ncell = gw * gh;
    const Py_ssize_t sr[] = {nc, ncell}, ss[] = {ncell + 1};
    if (arr_get(ob[3], fn, "cmin", E_F32, 0, 2, sr, &a[3]) < 0 ||
        arr_get(ob[4], fn, "cmax", E_F32, 0, 2, sr, &a[4]) < 0 ||
        arr_get(ob[5], fn, "start", E_I64, 0, 1, ss, &a[5]) < 0 ||
        arr_get(ob[6], fn, "items", E_I32, 1, 1, s1, &a[6]) < 0 ||
        arr_get(ob[8], fn, "fmin", E_F64, 1, 1, s1, &a[8]) < 0 ||
        arr_get(ob[9], fn, "fmax", E_F64, 1, 1, s1, &a[9]) < 0)
        goto done;
    const Py_ssize_t si2[] = {LEN(a[6], 0), 2};
    if (arr_get(ob[7], fn, "irng", E_F32, 1, 2, si2, &a[7]) < 0)
        goto done;
    if (LEN(a[8], 0) < ncell || LEN(a[9], 0) < ncell) {
        PyErr_Format(PyExc_ValueError, "%s: `fmin`, `fmax` shorter than the "
                     "grid", fn);
        goto done;
    }
    int32_t *counts = DATA(a[2], int32_t), *items = DATA(a[6], int32_t);
    float *irng = DATA(a[7], float);
    const float *cmin = DATA(a[3], float), *cmax = DATA(a[4], float);
    const int64_t *start = DATA(a[5], int64_t);
    double *fmin = DATA(a[8], double), *fmax = DATA(a[9], double);
    const Py_ssize_t nitems = LEN(a[6], 0);
    if (start[ncell] != nitems) {
        PyErr_Format(PyExc_ValueError,
                     "%s: `items` has %zd entries, `start` ends at %lld", fn,
                     nitems, (long long)start[ncell]);
        goto done;
    }
    /* The write cursors are int32 (one per chunk and cell): refuse a grid
     * whose cell lists hold more entries than they can count */
    if (start[ncell] > INT32_MAX) {
        PyErr_Format(PyExc_MemoryError,
                     "%s: %lld cell-list entries exceed the grid's int32 "
                     "cursors", fn, (long long)start[ncell]);
        goto done;
    }
    const Py_ssize_t per = nc > 0 ? (nf + nc - 1) / nc : 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (ncell > PAR_MIN)
    for (Py_ssize_t k = 0; k < ncell; k++) {
        int64_t acc = start[k];
        double lo = INFINITY, hi = -INFINITY;
        for (Py_ssize_t c = 0; c < nc; c++) {
            int32_t n = counts[c * ncell + k];
            counts[c * ncell + k] = (int32_t)acc;
            acc += n;
            lo = dmin(lo, cmin[c * ncell + k]);
            hi = dmax(hi, cmax[c * ncell + k]);
        }
        fmin[k] = lo;
        fmax[k] = hi;
    }
#pragma omp parallel for schedule(static) if (nf > PAR_MIN)
    for (Py_ssize_t c = 0; c < nc; c++) {
        int32_t *cur = counts + c * ncell;
        Py_ssize_t j1 = (c + 1) * per < nf ? (c + 1) * per : nf;
        for (Py_ssize_t j = c * per; j < j1; j++) {
            Py_ssize_t x0, x1, y0, y1;
            float lo, hi;
            if (!tri_bins(&g, j, &x0, &x1, &y0, &y1, &lo, &hi))
                continue;
            for (Py_ssize_t yy = y0; yy <= y1; yy++)
                for (Py_ssize_t xx = x0; xx <= x1; xx++) {
                    const int32_t e = cur[yy * gw + xx]++;
                    items[e] = (int32_t)j;
                    irng[2 * e] = lo;
                    irng[2 * e + 1] = hi;
                }
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 10);
    return ret;
}

/* hf_pyramid(fmin, fmax, off, dims): every level above the leaves, the min
 * / max over 2 x 2 nodes of the level below. */
PyObject *k_hf_pyramid(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_pyramid";
    PyObject *ob[4];
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOO:hf_pyramid", &ob[0], &ob[1], &ob[2],
                          &ob[3]))
        return NULL;
    const Py_ssize_t s1[] = {ANY}, sd[] = {ANY, 2};
    if (arr_get(ob[0], fn, "fmin", E_F64, 1, 1, s1, &a[0]) < 0 ||
        arr_get(ob[1], fn, "fmax", E_F64, 1, 1, s1, &a[1]) < 0 ||
        arr_get(ob[2], fn, "off", E_I64, 0, 1, s1, &a[2]) < 0 ||
        arr_get(ob[3], fn, "dims", E_I64, 0, 2, sd, &a[3]) < 0 ||
        arr_dim(&a[3], fn, "dims", 0, LEN(a[2], 0)) < 0 ||
        arr_dim(&a[1], fn, "fmax", 0, LEN(a[0], 0)) < 0)
        goto done;
    double *fmin = DATA(a[0], double), *fmax = DATA(a[1], double);
    const int64_t *off = DATA(a[2], int64_t), *dims = DATA(a[3], int64_t);
    const Py_ssize_t nl = LEN(a[2], 0);
    if (nl > 0 && off[nl - 1] + dims[2 * nl - 2] * dims[2 * nl - 1] >
                      LEN(a[0], 0)) {
        PyErr_Format(PyExc_ValueError, "%s: `fmin` shorter than the pyramid",
                     fn);
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t lev = 1; lev < nl; lev++) {
        const int64_t o0 = off[lev - 1], w0 = dims[2 * lev - 2],
                      h0 = dims[2 * lev - 1];
        const int64_t o1 = off[lev], w1 = dims[2 * lev], h1 = dims[2 * lev + 1];
#pragma omp parallel for schedule(static) if (w1 * h1 > PAR_MIN)
        for (int64_t k = 0; k < w1 * h1; k++) {
            int64_t iy = k / w1, ix = k % w1;
            double lo = INFINITY, hi = -INFINITY;
            for (int dy = 0; dy < 2; dy++) {
                int64_t y = 2 * iy + dy;
                if (y >= h0)
                    continue;
                for (int dx = 0; dx < 2; dx++) {
                    int64_t x = 2 * ix + dx;
                    if (x >= w0)
                        continue;
                    lo = dmin(lo, fmin[o0 + y * w0 + x]);
                    hi = dmax(hi, fmax[o0 + y * w0 + x]);
                }
            }
            fmin[o1 + k] = lo;
            fmax[o1 + k] = hi;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}

/* Entries of a leaf whose gap hf_gaps looks for (a longer list gets none:
 * its split would need a buffer of its own) */
#define GAP_MAX_ENTRIES 512

/* hf_gaps(start, irng, off, dims, fmin, fmax, gap): each node's depth gap.
 *
 * A node's depth range [fmin, fmax] bounds its triangles along the view
 * axis; a surface and the completed back behind it (a solid's front and
 * back) leave most of it empty, and a ray inside the solid (one from a
 * receiver hidden under the caster) passes that range at every node on
 * its way out. gap[k] = (glo, ghi), glo < ghi: no triangle of node k has
 * depth strictly between glo and ghi, so the node's triangles lie in
 * [fmin, glo] and [ghi, fmax]; glo >= ghi: no gap.
 *
 * A leaf's gap splits its entries (increasing ids: the front surface's
 * before the back's) at the point where the first ones all lie below the
 * others, or all above them, by the widest margin. A parent's is the
 * widest empty interval between its children's covered intervals. Every
 * bound comes from the entries' own (padded) ranges: a ray meets a
 * triangle of the node only at a depth the bound keeps. */
PyObject *k_hf_gaps(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_gaps";
    PyObject *ob[7];
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOO:hf_gaps", &ob[0], &ob[1], &ob[2],
                          &ob[3], &ob[4], &ob[5], &ob[6]))
        return NULL;
    const Py_ssize_t s1[] = {ANY}, sd[] = {ANY, 2};
    if (arr_get(ob[0], fn, "start", E_I64, 0, 1, s1, &a[0]) < 0 ||
        arr_get(ob[1], fn, "irng", E_F32, 0, 2, sd, &a[1]) < 0 ||
        arr_get(ob[2], fn, "off", E_I64, 0, 1, s1, &a[2]) < 0 ||
        arr_get(ob[3], fn, "dims", E_I64, 0, 2, sd, &a[3]) < 0 ||
        arr_dim(&a[3], fn, "dims", 0, LEN(a[2], 0)) < 0 ||
        arr_get(ob[4], fn, "fmin", E_F64, 0, 1, s1, &a[4]) < 0)
        goto done;
    const Py_ssize_t nn = LEN(a[4], 0);
    const Py_ssize_t sn[] = {nn}, sg[] = {nn, 2};
    if (arr_get(ob[5], fn, "fmax", E_F64, 0, 1, sn, &a[5]) < 0 ||
        arr_get(ob[6], fn, "gap", E_F64, 1, 2, sg, &a[6]) < 0)
        goto done;
    const int64_t *start = DATA(a[0], int64_t), *off = DATA(a[2], int64_t);
    const int64_t *dims = DATA(a[3], int64_t);
    const float *irng = DATA(a[1], float);
    const double *fmin = DATA(a[4], double), *fmax = DATA(a[5], double);
    double *gap = DATA(a[6], double);
    const Py_ssize_t nl = LEN(a[2], 0);
    if (nl < 1 || off[0] != 0 || LEN(a[0], 0) != dims[0] * dims[1] + 1 ||
        off[nl - 1] + dims[2 * nl - 2] * dims[2 * nl - 1] > nn ||
        start[LEN(a[0], 0) - 1] != LEN(a[1], 0)) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent grid arrays", fn);
        goto done;
    }
    const int64_t ncell = dims[0] * dims[1];
    /* Every level inside the arrays, and the cell lists in order: the
     * passes below index by them */
    for (Py_ssize_t l = 0; l < nl; l++)
        if (off[l] < 0 || off[l] + dims[2 * l] * dims[2 * l + 1] > nn) {
            PyErr_Format(PyExc_ValueError, "%s: inconsistent grid arrays", fn);
            goto done;
        }
    for (int64_t k = 0; k < ncell; k++)
        if (start[k] < 0 || start[k] > start[k + 1]) {
            PyErr_Format(PyExc_ValueError, "%s: `start` is not a CSR row index",
                         fn);
            goto done;
        }
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(dynamic, 1024) if (ncell > PAR_MIN)
    for (int64_t k = 0; k < ncell; k++) {
        const int64_t e0 = start[k], n = start[k + 1] - e0;
        double glo = 0.0, ghi = 0.0, best = 0.0;
        if (n >= 2 && n <= GAP_MAX_ENTRIES) {
            /* suf_lo[i], suf_hi[i]: min lo and max hi of entries i.. */
            float suf_lo[GAP_MAX_ENTRIES], suf_hi[GAP_MAX_ENTRIES];
            const float *q = irng + 2 * e0;
            suf_lo[n - 1] = q[2 * (n - 1)];
            suf_hi[n - 1] = q[2 * (n - 1) + 1];
            for (int64_t i = n - 2; i >= 0; i--) {
                suf_lo[i] = q[2 * i] < suf_lo[i + 1] ? q[2 * i] : suf_lo[i + 1];
                suf_hi[i] = q[2 * i + 1] > suf_hi[i + 1] ? q[2 * i + 1]
                                                         : suf_hi[i + 1];
            }
            float pre_lo = q[0], pre_hi = q[1];
            for (int64_t i = 1; i < n; i++) {
                /* entries ..i-1 below entries i.., or above them */
                double below = (double)suf_lo[i] - (double)pre_hi;
                double above = (double)pre_lo - (double)suf_hi[i];
                if (below > best) {
                    best = below;
                    glo = pre_hi;
                    ghi = suf_lo[i];
                }
                if (above > best) {
                    best = above;
                    glo = suf_hi[i];
                    ghi = pre_lo;
                }
                pre_lo = q[2 * i] < pre_lo ? q[2 * i] : pre_lo;
                pre_hi = q[2 * i + 1] > pre_hi ? q[2 * i + 1] : pre_hi;
            }
        }
        gap[2 * k] = glo;
        gap[2 * k + 1] = best > 0.0 ? ghi : glo;
    }
    for (Py_ssize_t lev = 1; lev < nl; lev++) {
        const int64_t o0 = off[lev - 1], w0 = dims[2 * lev - 2],
                      h0 = dims[2 * lev - 1];
        const int64_t o1 = off[lev], w1 = dims[2 * lev], h1 = dims[2 * lev + 1];
#pragma omp parallel for schedule(static) if (w1 * h1 > PAR_MIN)
        for (int64_t k = 0; k < w1 * h1; k++) {
            const int64_t iy = k / w1, ix = k % w1;
            /* The children's covered intervals, sorted by their low end */
            double lo[8], hi[8];
            int m = 0;
            for (int dy = 0; dy < 2; dy++) {
                const int64_t y = 2 * iy + dy;
                if (y >= h0)
                    continue;
                for (int dx = 0; dx < 2; dx++) {
                    const int64_t x = 2 * ix + dx;
                    if (x >= w0)
                        continue;
                    const int64_t c = o0 + y * w0 + x;
                    if (!(fmin[c] <= fmax[c]))
                        continue;
                    double part[2][2] = {{fmin[c], fmax[c]}, {0.0, -1.0}};
                    if (gap[2 * c] < gap[2 * c + 1]) {
                        part[0][1] = gap[2 * c];
                        part[1][0] = gap[2 * c + 1];
                        part[1][1] = fmax[c];
                    }
                    for (int p = 0; p < 2; p++) {
                        if (!(part[p][0] <= part[p][1]))
                            continue;
                        int i = m++;
                        while (i > 0 && lo[i - 1] > part[p][0]) {
                            lo[i] = lo[i - 1];
                            hi[i] = hi[i - 1];
                            i--;
                        }
                        lo[i] = part[p][0];
                        hi[i] = part[p][1];
                    }
                }
            }
            double glo = 0.0, ghi = 0.0, best = 0.0;
            if (m > 0) {
                double reach = hi[0];
                for (int i = 1; i < m; i++) {
                    if (lo[i] - reach > best) {
                        best = lo[i] - reach;
                        glo = reach;
                        ghi = lo[i];
                    }
                    reach = dmax(reach, hi[i]);
                }
            }
            gap[2 * (o1 + k)] = glo;
            gap[2 * (o1 + k) + 1] = best > 0.0 ? ghi : glo;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* ---------------------------------------------------------------- queries */

/* The scene as the traversal reads it. */
typedef struct {
    const float *v;
    const int32_t *faces;
    const double *P, *lo, *hi;
    double gx, gy, cell, pad;
    const int64_t *off, *dims;
    const double *fmin, *fmax;
    const int64_t *start;
    const int32_t *items;
    /* Each cell-list entry's triangle depth range (lo, hi), beside its
     * triangle id: the leaf test reads them in order, not the triangle's */
    const float *irng;
    /* The nodes' slabs (hf_slabs: nx, ny, nz, lo, hi); NULL: none */
    const double *sl;
    /* The nodes' depth gaps (hf_gaps: glo, ghi); NULL: none */
    const double *gap;
    int nlev;
    /* A proxy (hf_proxy): its leaves bound geometry not built yet; a ray
     * whose depth range meets a non-empty leaf may hit it */
    int proxy;
} Scene;

/* [*t0, *t1] restricted to a + b t >= 0 (empty: t0 > t1). */
static inline void clip(double a, double b, double *t0, double *t1)
{
    if (b > 0.0)
        *t0 = dmax(*t0, -a / b);
    else if (b < 0.0)
        *t1 = dmin(*t1, -a / b);
    else if (a < 0.0)
        *t1 = -INFINITY;
}

/* Part of [*t0, *t1] where the ray's pixel position is in [x0, x1] x [y0,
 * y1]. r = (ax, bx, ay, by, aw, bw, af, bf): hx = ax + bx t etc. With hw >
 * 0, x >= x0 is hx - x0 hw >= 0: affine in t. */
static inline void node_span(const double *r, double x0, double x1, double y0,
                             double y1, double *t0, double *t1)
{
    clip(r[0] - x0 * r[4], r[1] - x0 * r[5], t0, t1);
    clip(x1 * r[4] - r[0], x1 * r[5] - r[1], t0, t1);
    clip(r[2] - y0 * r[4], r[3] - y0 * r[5], t0, t1);
    clip(y1 * r[4] - r[2], y1 * r[5] - r[3], t0, t1);
}

/* [*t0, *t1] restricted to where the ray's depth (affine in t) is in [lo,
 * hi]; empty (t0 > t1) where it misses. The ranges are widened by the depth
 * pad (_constants.HEIGHTFIELD_PAD_REL), far above the rounding of these
 * clips, so a point where the ray meets a triangle stays inside the spans
 * of every node that holds it. */
static inline void depth_clip(const double *r, double lo, double hi,
                              double *t0, double *t1)
{
    clip(r[6] - lo, r[7], t0, t1);
    clip(hi - r[6], -r[7], t0, t1);
}

/* [*t0, *t1] restricted to where the ray's depth meets node k's range,
 * less its gap (hf_gaps): the hull of the parts in [fmin, glo] and [ghi,
 * fmax]; without a gap, depth_clip's span bit for bit. */
static inline void range_clip(const Scene *s, int64_t k, const double *r,
                              double *t0, double *t1)
{
    const double *g = s->gap == NULL ? NULL : s->gap + 2 * k;
    if (g == NULL || !(g[0] < g[1])) {
        depth_clip(r, s->fmin[k], s->fmax[k], t0, t1);
        return;
    }
    double a0 = *t0, a1 = *t1, b0 = *t0, b1 = *t1;
    depth_clip(r, s->fmin[k], g[0], &a0, &a1);
    depth_clip(r, g[1], s->fmax[k], &b0, &b1);
    const int ka = a0 <= a1, kb = b0 <= b1;
    if (ka && kb) {
        *t0 = dmin(a0, b0);
        *t1 = dmax(a1, b1);
    } else if (ka) {
        *t0 = a0;
        *t1 = a1;
    } else {
        *t0 = b0;
        *t1 = b1;
    }
}

/* [*t0, *t1] restricted to the slab of node k (hf_slabs), where the ray's
 * point bo + t d (rebased parameter) has n . x in [lo, hi]: affine in t, as
 * the depth. A node with no slab (n = 0, infinite bounds) cuts nothing. */
static inline void slab_clip(const Scene *s, int64_t k, const double *bo,
                             const double *d, double *t0, double *t1)
{
    if (s->sl == NULL)
        return;
    const double *q = s->sl + 5 * k;
    const double a = q[0] * bo[0] + q[1] * bo[1] + q[2] * bo[2];
    const double b = q[0] * d[0] + q[1] * d[1] + q[2] * d[2];
    clip(a - q[3], b, t0, t1);
    clip(q[4] - a, -b, t0, t1);
}

/* Clip the ray to the mesh's box and depth range [flo, fhi]; fill r.
 * Returns 0 if nothing is left, else 1 with [*t0, *t1] the clipped part of
 * (0, tmax) in the ray's parameter and r holding the rows of P along the
 * ray rebased at the box entry *base: row m at t is r[2m] + r[2m + 1] (t -
 * base); bo the ray's point there (local frame). */
static int setup(const double *o, const double *d, double tmax,
                 const Scene *s, double flo, double fhi, double *r,
                 double *t0p, double *t1p, double *base, double *bo)
{
    double t0 = 0.0, t1 = tmax;
    for (int k = 0; k < 3; k++) {
        if (d[k] == 0.0) {
            if (o[k] < s->lo[k] || o[k] > s->hi[k])
                return 0;
            continue;
        }
        double a = (s->lo[k] - o[k]) / d[k], b = (s->hi[k] - o[k]) / d[k];
        if (a > b) {
            double tmp = a;
            a = b;
            b = tmp;
        }
        t0 = dmax(t0, a);
        t1 = dmin(t1, b);
    }
    if (!(t0 <= t1))
        return 0;
    /* Rebase at the clipped start: the rows' constant terms are then of the
     * size of the mesh's own coordinates, whatever the origin's distance */
    double bx = o[0] + t0 * d[0], by = o[1] + t0 * d[1], bz = o[2] + t0 * d[2];
    bo[0] = bx;
    bo[1] = by;
    bo[2] = bz;
    const double *P = s->P;
    for (int m = 0; m < 4; m++) {
        r[2 * m] = bx * P[m] + by * P[4 + m] + bz * P[8 + m] + P[12 + m];
        r[2 * m + 1] = d[0] * P[m] + d[1] * P[4 + m] + d[2] * P[8 + m];
    }
    /* Inside the depth range of all triangles (under perspective f = hw, so
     * hw > 0 on what is left: the screen conditions hold as written) */
    double s0 = 0.0, s1 = t1 - t0;
    clip(r[6] - flo, r[7], &s0, &s1);
    clip(fhi - r[6], -r[7], &s0, &s1);
    if (!(s0 <= s1))
        return 0;
    *t0p = t0 + s0;
    *t1p = t0 + s1;
    *base = t0;
    return 1;
}

/* The watertight test's shear of one ray (Woop, Benthin & Wald 2013). */
typedef struct {
    int kx, ky, kz;
    double sx, sy, sz, ox, oy, oz;
} Shear;

/* Watertight ray-triangle test in float64: t of the hit with 0 < t < tmax,
 * or -1. The vertices are sheared one at a time, so the edge function of an
 * edge two triangles share is the same products in opposite order, exactly
 * its negative: no ray slips between them (edges and vertices both), and
 * one exactly on an edge hits both. */
static inline double hit(const Scene *s, int64_t j, const Shear *h,
                         double tmax)
{
    const float *va = s->v + 3 * (Py_ssize_t)s->faces[3 * j];
    const float *vb = s->v + 3 * (Py_ssize_t)s->faces[3 * j + 1];
    const float *vc = s->v + 3 * (Py_ssize_t)s->faces[3 * j + 2];
    double az = va[h->kz] - h->oz, bz = vb[h->kz] - h->oz;
    double cz = vc[h->kz] - h->oz;
    double ax = (va[h->kx] - h->ox) - h->sx * az;
    double ay = (va[h->ky] - h->oy) - h->sy * az;
    double bx = (vb[h->kx] - h->ox) - h->sx * bz;
    double by = (vb[h->ky] - h->oy) - h->sy * bz;
    double cx = (vc[h->kx] - h->ox) - h->sx * cz;
    double cy = (vc[h->ky] - h->oy) - h->sy * cz;
    double u = cx * by - cy * bx;
    double w = ax * cy - ay * cx;
    double e = bx * ay - by * ax;
    if ((u < 0.0 || w < 0.0 || e < 0.0) && (u > 0.0 || w > 0.0 || e > 0.0))
        return -1.0;
    double det = u + w + e;
    if (det == 0.0)
        return -1.0;
    double t = (u * az + w * bz + e * cz) * h->sz / det;
    return (t > 0.0 && t < tmax) ? t : -1.0;
}

/* The smallest pyramid node (*lev, *nx, *ny) whose screen box holds the
 * ray's screen positions over [sa, sb] (rebased parameter) widened by the
 * pad; left at the root unless the positions at both ends are known. Both
 * ends have hw > 0 (in front), so the segment between them projects to the
 * segment between their pixels: its box is theirs. The ray's part outside
 * the leaf cells has nothing to meet (every triangle's padded box is
 * inside them), so the box is clamped to the grid. Starting there instead
 * of at the root visits every leaf the root's walk would: only the nodes
 * above it, which hold the whole segment, are skipped. */
static inline void start_node(const Scene *s, const double *r, double sa,
                              double sb, int *lev, int64_t *nx, int64_t *ny)
{
    double wa = r[4] + r[5] * sa, wb = r[4] + r[5] * sb;
    if (!(wa > 0.0) || !(wb > 0.0))
        return;
    double xa = (r[0] + r[1] * sa) / wa, xb = (r[0] + r[1] * sb) / wb;
    double ya = (r[2] + r[3] * sa) / wa, yb = (r[2] + r[3] * sb) / wb;
    /* The pad covers the rounding of these divisions (its own reason,
     * _constants.HEIGHTFIELD_PAD_PX): twice it, so that the node's padded
     * span still holds the segment with a pad to spare */
    const double m = 2.0 * s->pad;
    double x0 = (dmin(xa, xb) - m - s->gx) / s->cell;
    double x1 = (dmax(xa, xb) + m - s->gx) / s->cell;
    double y0 = (dmin(ya, yb) - m - s->gy) / s->cell;
    double y1 = (dmax(ya, yb) + m - s->gy) / s->cell;
    if (!(isfinite(x0) && isfinite(x1) && isfinite(y0) && isfinite(y1)))
        return;
    const double w = (double)s->dims[0], h = (double)s->dims[1];
    /* Clamped in floating point first: the casts below stay in range */
    x0 = dmin(dmax(floor(x0), 0.0), w - 1.0);
    x1 = dmin(dmax(floor(x1), 0.0), w - 1.0);
    y0 = dmin(dmax(floor(y0), 0.0), h - 1.0);
    y1 = dmin(dmax(floor(y1), 0.0), h - 1.0);
    const int64_t cx0 = (int64_t)x0, cx1 = (int64_t)x1;
    const int64_t cy0 = (int64_t)y0, cy1 = (int64_t)y1;
    /* The level where both corners fall in one node: above the highest bit
     * in which their cell coordinates differ */
    uint64_t diff = (uint64_t)((cx0 ^ cx1) | (cy0 ^ cy1));
    int l = 0;
    while (diff >> l)
        l++;
    if (l > s->nlev - 1)
        return;
    *lev = l;
    *nx = cx0 >> l;
    *ny = cy0 >> l;
}

/* The first hit of ray (o, d) in (0, tmax) into *tbest, *pbest (left as
 * they are if none: inf, -1), any hit if any_hit. */
static void trace(const Scene *s, const double *o, const double *d,
                  double tmax, int any_hit, double *tbest, int64_t *pbest)
{
    const int nlev = s->nlev;
    /* Watertight test's shear (Woop et al.): kz the direction's largest
     * axis */
    int kz = 0;
    if (fabs(d[1]) > fabs(d[kz]))
        kz = 1;
    if (fabs(d[2]) > fabs(d[kz]))
        kz = 2;
    if (d[kz] == 0.0)
        return;
    Shear h;
    h.kz = kz;
    h.kx = (kz + 1) % 3;
    h.ky = (h.kx + 1) % 3;
    if (d[kz] < 0.0) {
        int tmp = h.kx;
        h.kx = h.ky;
        h.ky = tmp;
    }
    h.sx = d[h.kx] / d[kz];
    h.sy = d[h.ky] / d[kz];
    h.sz = 1.0 / d[kz];
    h.ox = o[h.kx];
    h.oy = o[h.ky];
    h.oz = o[kz];
    const int64_t top = s->off[nlev - 1];
    double r[8], t0, t1, base, bo[3];
    if (!setup(o, d, tmax, s, s->fmin[top], s->fmax[top], r, &t0, &t1, &base,
               bo))
        return;
    /* The first node: the smallest that holds the ray's whole screen
     * segment (the root if that cannot be told); every node on the stack
     * has passed its screen and depth test, with its span in the rebased
     * parameter t - base */
    const double cell = s->cell, pad = s->pad, gx = s->gx, gy = s->gy;
    double sa = t0 - base, sb = t1 - base;
    int lev0 = nlev - 1;
    int64_t nx0 = 0, ny0 = 0;
    start_node(s, r, sa, sb, &lev0, &nx0, &ny0);
    const double size = cell * (double)((int64_t)1 << lev0);
    const double xa0 = gx + nx0 * size, ya0 = gy + ny0 * size;
    node_span(r, xa0 - pad, xa0 + size + pad, ya0 - pad, ya0 + size + pad, &sa,
              &sb);
    const int64_t k0 = s->off[lev0] + ny0 * s->dims[2 * lev0] + nx0;
    range_clip(s, k0, r, &sa, &sb);
    slab_clip(s, k0, bo, d, &sa, &sb);
    if (!(sa <= sb))
        return;
    double best = INFINITY;
    int64_t prim = -1;
    int st_l[STACK];
    int64_t st_x[STACK], st_y[STACK];
    double st_a[STACK], st_b[STACK];
    st_l[0] = lev0;
    st_x[0] = nx0;
    st_y[0] = ny0;
    st_a[0] = sa;
    st_b[0] = sb;
    int sp = 1;
    while (sp > 0) {
        sp--;
        const int lev = st_l[sp];
        const int64_t ix = st_x[sp], iy = st_y[sp];
        sa = st_a[sp];
        sb = st_b[sp];
        if (sa + base >= best)
            continue;
        if (lev == 0 && s->proxy) {
            /* The leaf passed its depth test: its range is not empty and
             * the ray's depth over the leaf meets it */
            best = sa + base;
            prim = 0;
            goto found;
        }
        if (lev == 0) {
            const int64_t k = s->off[0] + iy * s->dims[0] + ix;
            /* The ray's depth over the leaf: a triangle whose (padded)
             * depth range it misses cannot be met here, and where the ray
             * does meet it, the point is in a leaf whose span holds it,
             * where this test passes */
            const double fa = r[6] + r[7] * sa, fb = r[6] + r[7] * sb;
            const double rlo = dmin(fa, fb), rhi = dmax(fa, fb);
            for (int64_t e = s->start[k]; e < s->start[k + 1]; e++) {
                if (s->irng[2 * e + 1] < rlo || s->irng[2 * e] > rhi)
                    continue;
                const int64_t j = s->items[e];
                double t = hit(s, j, &h, tmax);
                if (t >= 0.0 && (t < best || (t == best && j < prim))) {
                    best = t;
                    prim = j;
                    if (any_hit)
                        goto found;
                }
            }
            continue;
        }
        /* Children nearest first (popped in that order): for the first hit,
         * a hit found early culls every node that starts beyond it */
        int n = 0;
        double ca[4], cb[4];
        int64_t cxs[4], cys[4];
        const int64_t w1 = s->dims[2 * (lev - 1)], h1 = s->dims[2 * lev - 1];
        const double half = cell * (double)((int64_t)1 << (lev - 1));
        /* The children's spans: [sa, sb] already holds the node's padded
         * box, whose sides are the children's outer sides (the same
         * integers plus the same pad: the same clips), so only the two
         * middle lines, each side's padded copy, clip them: 4 divisions
         * per node, not 16, and the same spans bit for bit */
        const double xm = gx + (2 * ix + 1) * half, ym = gy + (2 * iy + 1) * half;
        double xs[2][2], ys[2][2];
        xs[0][0] = xs[1][0] = ys[0][0] = ys[1][0] = sa;
        xs[0][1] = xs[1][1] = ys[0][1] = ys[1][1] = sb;
        clip((xm + pad) * r[4] - r[0], (xm + pad) * r[5] - r[1], &xs[0][0],
             &xs[0][1]);
        clip(r[0] - (xm - pad) * r[4], r[1] - (xm - pad) * r[5], &xs[1][0],
             &xs[1][1]);
        clip((ym + pad) * r[4] - r[2], (ym + pad) * r[5] - r[3], &ys[0][0],
             &ys[0][1]);
        clip(r[2] - (ym - pad) * r[4], r[3] - (ym - pad) * r[5], &ys[1][0],
             &ys[1][1]);
        for (int dy = 0; dy < 2; dy++) {
            const int64_t cy = 2 * iy + dy;
            if (cy >= h1 || !(ys[dy][0] <= ys[dy][1]))
                continue;
            for (int dx = 0; dx < 2; dx++) {
                const int64_t cx = 2 * ix + dx;
                if (cx >= w1)
                    continue;
                double a2 = dmax(xs[dx][0], ys[dy][0]);
                double b2 = dmin(xs[dx][1], ys[dy][1]);
                if (!(a2 <= b2))
                    continue;
                const int64_t kk = s->off[lev - 1] + cy * w1 + cx;
                range_clip(s, kk, r, &a2, &b2);
                slab_clip(s, kk, bo, d, &a2, &b2);
                if (!(a2 <= b2))
                    continue;
                /* insertion by entry, farthest first */
                int m = n;
                while (m > 0 && ca[m - 1] < a2) {
                    ca[m] = ca[m - 1];
                    cb[m] = cb[m - 1];
                    cxs[m] = cxs[m - 1];
                    cys[m] = cys[m - 1];
                    m--;
                }
                ca[m] = a2;
                cb[m] = b2;
                cxs[m] = cx;
                cys[m] = cy;
                n++;
            }
        }
        for (int m = 0; m < n; m++) {
            st_l[sp] = lev - 1;
            st_x[sp] = cxs[m];
            st_y[sp] = cys[m];
            st_a[sp] = ca[m];
            st_b[sp] = cb[m];
            sp++;
        }
    }
found:
    if (prim >= 0) {
        *tbest = best;
        *pbest = prim;
    }
}

/* Parse the scene arguments (v, faces, P, lo, hi, gx, gy, cell, pad, off,
 * dims, fmin, fmax, start, items, irng, sl, gap) of ob / the doubles into
 * s; a[0..13] receive the buffers. sl: the nodes' slabs (nodes, 5), gap:
 * their depth gaps (nodes, 2); no rows for none (a proxy's). */
static int get_scene(const char *fn, PyObject **ob, double gx, double gy,
                     double cell, double pad, Arr *a, Scene *s)
{
    const Py_ssize_t s3[] = {ANY, 3}, s44[] = {4, 4}, s1[] = {ANY};
    const Py_ssize_t sd[] = {ANY, 2}, sx[] = {3}, s5[] = {ANY, 5};
    if (arr_get(ob[0], fn, "v", E_F32, 0, 2, s3, &a[0]) < 0 ||
        arr_get(ob[1], fn, "faces", E_I32, 0, 2, s3, &a[1]) < 0 ||
        arr_get(ob[2], fn, "P", E_F64, 0, 2, s44, &a[2]) < 0 ||
        arr_get(ob[3], fn, "lo", E_F64, 0, 1, sx, &a[3]) < 0 ||
        arr_get(ob[4], fn, "hi", E_F64, 0, 1, sx, &a[4]) < 0 ||
        arr_get(ob[5], fn, "off", E_I64, 0, 1, s1, &a[5]) < 0 ||
        arr_get(ob[6], fn, "dims", E_I64, 0, 2, sd, &a[6]) < 0 ||
        arr_get(ob[7], fn, "fmin", E_F64, 0, 1, s1, &a[7]) < 0 ||
        arr_get(ob[8], fn, "fmax", E_F64, 0, 1, s1, &a[8]) < 0 ||
        arr_get(ob[9], fn, "start", E_I64, 0, 1, s1, &a[9]) < 0 ||
        arr_get(ob[10], fn, "items", E_I32, 0, 1, s1, &a[10]) < 0 ||
        arr_get(ob[11], fn, "irng", E_F32, 0, 2, sd, &a[11]) < 0 ||
        arr_get(ob[12], fn, "sl", E_F64, 0, 2, s5, &a[12]) < 0 ||
        arr_get(ob[13], fn, "gap", E_F64, 0, 2, sd, &a[13]) < 0 ||
        arr_dim(&a[11], fn, "irng", 0, LEN(a[10], 0)) < 0 ||
        arr_dim(&a[6], fn, "dims", 0, LEN(a[5], 0)) < 0 ||
        arr_dim(&a[8], fn, "fmax", 0, LEN(a[7], 0)) < 0)
        return -1;
    const Py_ssize_t nl = LEN(a[5], 0);
    if (nl < 1 || nl > MAX_LEVELS) {
        PyErr_Format(PyExc_ValueError, "%s: %zd pyramid levels", fn, nl);
        return -1;
    }
    s->v = DATA(a[0], float);
    s->faces = DATA(a[1], int32_t);
    s->P = DATA(a[2], double);
    s->lo = DATA(a[3], double);
    s->hi = DATA(a[4], double);
    s->off = DATA(a[5], int64_t);
    s->dims = DATA(a[6], int64_t);
    s->fmin = DATA(a[7], double);
    s->fmax = DATA(a[8], double);
    s->start = DATA(a[9], int64_t);
    s->items = DATA(a[10], int32_t);
    s->irng = DATA(a[11], float);
    s->sl = LEN(a[12], 0) > 0 ? DATA(a[12], double) : NULL;
    s->gap = LEN(a[13], 0) > 0 ? DATA(a[13], double) : NULL;
    s->gx = gx;
    s->gy = gy;
    s->cell = cell;
    s->pad = pad;
    s->nlev = (int)nl;
    s->proxy = 0;
    /* The sizes the traversal relies on: the pyramid inside fmin, one
     * leaf-level CSR row per cell */
    const int64_t *off = s->off, *dims = s->dims;
    if (off[nl - 1] + 1 > LEN(a[7], 0) ||
        LEN(a[9], 0) != dims[0] * dims[1] + 1 || off[0] != 0 ||
        (s->sl != NULL && LEN(a[12], 0) < LEN(a[7], 0)) ||
        (s->gap != NULL && LEN(a[13], 0) < LEN(a[7], 0))) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent grid arrays", fn);
        return -1;
    }
    return 0;
}

/* Rays per parallel work item: enough to hide the scheduling cost. */
#define BLOCK 256

/* The arguments both queries share: the scene's (a[0..13]) and the rays'
 * origins and directions (a[14], a[15], n of them); ob[16], ob[17] are
 * left for the query's own. 0, or -1 with an exception set. */
static int query_args(PyObject *args, const char *fn, PyObject **ob, Arr *a,
                      Scene *s, Py_ssize_t *n)
{
    char format[64];
    double gx, gy, cell, pad;
    snprintf(format, sizeof format, "OOOOOddddOOOOOOOOOOOOO:%s", fn);
    if (!PyArg_ParseTuple(args, format, &ob[0], &ob[1], &ob[2], &ob[3], &ob[4],
                          &gx, &gy, &cell, &pad, &ob[5], &ob[6], &ob[7], &ob[8],
                          &ob[9], &ob[10], &ob[11], &ob[12], &ob[13], &ob[14],
                          &ob[15], &ob[16], &ob[17]))
        return -1;
    if (get_scene(fn, ob, gx, gy, cell, pad, a, s) < 0)
        return -1;
    const Py_ssize_t s3[] = {ANY, 3};
    if (arr_get(ob[14], fn, "o", E_F32, 0, 2, s3, &a[14]) < 0)
        return -1;
    *n = LEN(a[14], 0);
    const Py_ssize_t sn3[] = {*n, 3};
    return arr_get(ob[15], fn, "d", E_F32, 0, 2, sn3, &a[15]);
}

/* hf_occluded(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin, fmax,
 * start, items, irng, sl, gap, o, d, tmax, out): out[i] = the segment o[i] +
 * t d[i], 0 < t < tmax[i], hits a triangle; o, d (n, 3) and tmax (n,)
 * float32, as Embree takes them. */
static PyObject *occluded(PyObject *args, const char *fn, int proxy);

PyObject *k_hf_occluded(PyObject *self, PyObject *args)
{
    return occluded(args, "hf_occluded", 0);
}

/* hf_maybe(...): hf_occluded's arguments for a proxy scene (hf_proxy's
 * leaves; v, faces, items, irng, sl and gap empty, start all zero): out[i]
 * = the segment meets a leaf whose depth range it enters, so it may hit
 * the geometry the proxy bounds; False: it cannot. */
PyObject *k_hf_maybe(PyObject *self, PyObject *args)
{
    return occluded(args, "hf_maybe", 1);
}

/* hf_any_maybe(...): hf_maybe's arguments; True if any ray may hit, found
 * with the walk stopping at the first such ray (out then marks the rays
 * found so far: at least one). */
PyObject *k_hf_any_maybe(PyObject *self, PyObject *args)
{
    return occluded(args, "hf_any_maybe", 2);
}

static PyObject *occluded(PyObject *args, const char *fn, int proxy)
{
    PyObject *ob[18];
    Arr a[18] = {0};
    PyObject *ret = NULL;
    Scene s;
    Py_ssize_t n;
    if (query_args(args, fn, ob, a, &s, &n) < 0)
        goto done;
    s.proxy = proxy != 0;
    const int any = proxy == 2;
    const Py_ssize_t sn[] = {n};
    if (arr_get(ob[16], fn, "tmax", E_F32, 0, 1, sn, &a[16]) < 0 ||
        arr_get(ob[17], fn, "out", E_BOOL, 1, 1, sn, &a[17]) < 0)
        goto done;
    const float *o = DATA(a[14], float), *d = DATA(a[15], float);
    const float *tm = DATA(a[16], float);
    char *out = DATA(a[17], char);
    int found = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(dynamic, BLOCK) if (n > BLOCK)
    for (Py_ssize_t i = 0; i < n; i++) {
        if (any) {
            int stop;
#pragma omp atomic read
            stop = found;
            if (stop) {
                out[i] = 0;
                continue;
            }
        }
        double t = INFINITY;
        int64_t j = -1;
        /* float32 rays, read exactly into float64 */
        const double oi[3] = {o[3 * i], o[3 * i + 1], o[3 * i + 2]};
        const double di[3] = {d[3 * i], d[3 * i + 1], d[3 * i + 2]};
        trace(&s, oi, di, tm[i], 1, &t, &j);
        out[i] = j >= 0;
        if (any && j >= 0) {
#pragma omp atomic write
            found = 1;
        }
    }
    Py_END_ALLOW_THREADS
    if (any)
        ret = PyBool_FromLong(found);
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 18);
    return ret;
}

/* hf_intersect(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin,
 * fmax, start, items, irng, sl, gap, o, d, t, prim): t[i], prim[i] = distance and
 * triangle of the first hit (left as they are if none). */
PyObject *k_hf_intersect(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_intersect";
    PyObject *ob[18];
    Arr a[18] = {0};
    PyObject *ret = NULL;
    Scene s;
    Py_ssize_t n;
    if (query_args(args, fn, ob, a, &s, &n) < 0)
        goto done;
    const Py_ssize_t sn[] = {n};
    if (arr_get(ob[16], fn, "t", E_F64, 1, 1, sn, &a[16]) < 0 ||
        arr_get(ob[17], fn, "prim", E_I64, 1, 1, sn, &a[17]) < 0)
        goto done;
    const float *o = DATA(a[14], float), *d = DATA(a[15], float);
    double *t = DATA(a[16], double);
    int64_t *prim = DATA(a[17], int64_t);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(dynamic, BLOCK) if (n > BLOCK)
    for (Py_ssize_t i = 0; i < n; i++) {
        const double oi[3] = {o[3 * i], o[3 * i + 1], o[3 * i + 2]};
        const double di[3] = {d[3 * i], d[3 * i + 1], d[3 * i + 2]};
        trace(&s, oi, di, INFINITY, 0, &t[i], &prim[i]);
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 18);
    return ret;
}

/* ------------------------------------------------------------------ proxy */

/* hf_proxy(depth, rays, planar, zdeep, P, gx, gy, cell, gw, gh,
 * pad, fpad, fmin, fmax, box): the leaf depth ranges of a proxy for the
 * reconstruction of a centre-sampled depth image not built yet.
 *
 * depth (h, w) in the camera's convention (planar: camera-space z), rays
 * the pixels' rays (pixel_rays_get): a pixel is reconstructed where its
 * point there (point_at, made as it is read) is finite; zdeep the planar
 * depth no back vertex passes (NaN: no back). P maps camera-space points to (hx, hy, hw, f) as the scene's.
 * Every triangle a pixel gives (front, back, stitches) has its vertices on
 * the rays of the valid pixels of its 3 x 3 neighbourhood (a corner vertex
 * is a mean of their points, its twin on its own ray), between their
 * nearest point and their points at zdeep: its screen box is inside the
 * neighbourhood's pixel centres and, f being affine, its depth range
 * inside the range of f over those points (both ends: f may grow or fall
 * with depth). Leaf k gets the union of the
 * ranges of the pixels whose box (widened by 2 pad) meets it, widened by
 * fpad; fmin > fmax where none does. box (6,) = min, max corner of the
 * points (deep ones included). */
PyObject *k_hf_proxy(PyObject *self, PyObject *args)
{
    static const char *fn = "hf_proxy";
    PyObject *ob[8];
    double zdeep, gx, gy, cell, pad, fpad;
    Py_ssize_t gw, gh;
    Arr a[12] = {0};
    PixelRays rays;
    PyObject *ret = NULL;
    double *pf = NULL;
    unsigned char *valid = NULL;
    int planar;
    if (!PyArg_ParseTuple(args, "OOpdOdddnnddOOO:hf_proxy", &ob[0], &ob[2],
                          &planar, &zdeep, &ob[3], &gx, &gy, &cell, &gw, &gh,
                          &pad, &fpad, &ob[4], &ob[5], &ob[6]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY}, s44[] = {4, 4}, s6[] = {6};
    if (arr_get(ob[0], fn, "depth", E_F64, 0, 2, s2, &a[0]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1), n = h * w;
    const Py_ssize_t sc[] = {gw * gh};
    if (pixel_rays_get(ob[2], fn, h, w, a + 7, &rays) < 0 ||
        arr_get(ob[3], fn, "P", E_F64, 0, 2, s44, &a[4]) < 0 ||
        arr_get(ob[4], fn, "fmin", E_F64, 1, 1, sc, &a[5]) < 0 ||
        arr_get(ob[5], fn, "fmax", E_F64, 1, 1, sc, &a[6]) < 0 ||
        arr_get(ob[6], fn, "box", E_F64, 1, 1, s6, &a[2]) < 0)
        goto done;
    const double *z = DATA(a[0], double), *P = DATA(a[4], double);
    double *fmin = DATA(a[5], double), *fmax = DATA(a[6], double);
    double *box = DATA(a[2], double);
    /* pf[2 i], pf[2 i + 1]: f at pixel i's point and at its deep point;
     * valid[i]: the pixel has a finite point (each made from its ray as it
     * is read: no array of the points) */
    pf = malloc((n > 0 ? 2 * n : 1) * sizeof *pf);
    valid = malloc(n > 0 ? n : 1);
    if (pf == NULL || valid == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const int deep = !isnan(zdeep);
    double acc[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY,
                     -INFINITY};
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel if (n > PAR_MIN)
    {
        double loc[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY,
                         -INFINITY};
#pragma omp for schedule(static)
        for (Py_ssize_t r = 0; r < h; r++) {
            for (Py_ssize_t col = 0; col < w; col++) {
                const Py_ssize_t i = r * w + col;
                double q[2][3], o[3], d[3];
                valid[i] = 0;
                if (!isfinite(z[i]))
                    continue;
                pixel_ray(&rays, r, col, o, d);
                point_at(z[i], o, d, planar, q[0]);
                if (!(isfinite(q[0][0]) && isfinite(q[0][1]) && isfinite(q[0][2])))
                    continue;
                valid[i] = 1;
                int nq = 1;
                if (deep && zdeep > q[0][2]) {
                    /* The pixel's ray at planar depth zdeep */
                    double t = (zdeep - o[2]) / d[2];
                    for (int k = 0; k < 3; k++)
                        q[1][k] = o[k] + t * d[k];
                    nq = isfinite(q[1][0] + q[1][1] + q[1][2]) ? 2 : 1;
                }
                /* Without a deep point the pixel's range is its point's f */
                for (int m = 0; m < nq; m++) {
                    double f = q[m][0] * P[3] + q[m][1] * P[7] + q[m][2] * P[11] +
                               P[15];
                    pf[2 * i + m] = f;
                    if (nq == 1)
                        pf[2 * i + 1] = f;
                    for (int k = 0; k < 3; k++) {
                        loc[k] = dmin(loc[k], q[m][k]);
                        loc[3 + k] = dmax(loc[3 + k], q[m][k]);
                    }
                }
            }
        }
#pragma omp critical(hf_proxy)
        for (int k = 0; k < 3; k++) {
            acc[k] = dmin(acc[k], loc[k]);
            acc[3 + k] = dmax(acc[3 + k], loc[3 + k]);
        }
    }
    /* Leaf (i, j) covers pixel x in [gx + i cell, gx + (i + 1) cell]; pixel
     * column c's box is [c - 0.5, c + 1.5] in pixel units (its neighbours'
     * centres) widened by 2 pad */
    const double m = 2.0 * pad;
#pragma omp parallel for schedule(static) if (gw * gh > PAR_MIN)
    for (Py_ssize_t k = 0; k < gw * gh; k++) {
        Py_ssize_t ci = k % gw, cj = k / gw;
        double x0 = gx + ci * cell, x1 = x0 + cell;
        double y0 = gy + cj * cell, y1 = y0 + cell;
        Py_ssize_t c0 = (Py_ssize_t)ceil(x0 - 1.5 - m);
        Py_ssize_t c1 = (Py_ssize_t)floor(x1 + 0.5 + m);
        Py_ssize_t r0 = (Py_ssize_t)ceil(y0 - 1.5 - m);
        Py_ssize_t r1 = (Py_ssize_t)floor(y1 + 0.5 + m);
        c0 = c0 < 0 ? 0 : c0;
        r0 = r0 < 0 ? 0 : r0;
        c1 = c1 > w - 1 ? w - 1 : c1;
        r1 = r1 > h - 1 ? h - 1 : r1;
        double lo = INFINITY, hi = -INFINITY;
        /* Pixels whose box meets the leaf, and their neighbourhoods: the
         * points of rows r0 - 1 .. r1 + 1, columns c0 - 1 .. c1 + 1 */
        Py_ssize_t ra = r0 - 1 < 0 ? 0 : r0 - 1, rb = r1 + 1 > h - 1 ? h - 1 : r1 + 1;
        Py_ssize_t ca = c0 - 1 < 0 ? 0 : c0 - 1, cb = c1 + 1 > w - 1 ? w - 1 : c1 + 1;
        int any = 0;
        for (Py_ssize_t r = r0; r <= r1 && !any; r++)
            for (Py_ssize_t c = c0; c <= c1; c++)
                if (valid[r * w + c]) {
                    any = 1;
                    break;
                }
        if (any) {
            for (Py_ssize_t r = ra; r <= rb; r++) {
                for (Py_ssize_t c = ca; c <= cb; c++) {
                    Py_ssize_t i = r * w + c;
                    if (!valid[i])
                        continue;
                    /* f may fall with depth (orthographic: f = -z under
                     * the contract's y-down NDC): both ends bound both
                     * sides */
                    lo = dmin(lo, dmin(pf[2 * i], pf[2 * i + 1]));
                    hi = dmax(hi, dmax(pf[2 * i], pf[2 * i + 1]));
                }
            }
            lo -= fpad;
            hi += fpad;
        }
        fmin[k] = lo;
        fmax[k] = hi;
    }
    Py_END_ALLOW_THREADS
    for (int k = 0; k < 6; k++)
        box[k] = acc[k];
    RETURN_NONE(ret);
done:
    free(pf);
    free(valid);
    arr_release(a, 12);
    return ret;
}
