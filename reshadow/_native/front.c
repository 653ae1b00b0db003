/* The front surface of a centre-sampled depth image in one kernel, and the
 * silhouette edges of a kept-triangle grid (reshadow.surface.front/back).
 *
 * centre_front builds what _centre_grid, keep_triangles, gather_faces and
 * the compaction built in turn, without their (h + 1, w + 1, 4, 3)
 * temporaries: corner vertices are computed where they are needed, ids
 * are given only to vertices a kept triangle uses, in the order the
 * compaction of the full grid gives them (corners row-major with their
 * four slots, then the pixels' middle points), so the mesh is the same
 * array for array. */
#include "native.h"

#include <stdlib.h>

/* Slot s of grid corner (i, j) is pixel (i - 1 + SR[s], j - 1 + SC[s]);
 * corner k of pixel (r, c) is grid corner (r + SR[k], c + SC[k]), where the
 * pixel sits in slot (k + 2) % 4 (the corner order of reshadow.surface). */
static const int SR[4] = {0, 0, 1, 1};
static const int SC[4] = {0, 1, 1, 0};

typedef struct {
    const double *pts;
    const unsigned char *valid;
    const int64_t *labels; /* NULL: one label */
    Py_ssize_t h, w;
} Grid;

/* Pixel of slot s of corner (i, j), or -1 when outside or without depth. */
static inline Py_ssize_t slot_pixel(const Grid *g, Py_ssize_t i, Py_ssize_t j,
                                    int s)
{
    Py_ssize_t r = i - 1 + SR[s], c = j - 1 + SC[s];
    if (r < 0 || r >= g->h || c < 0 || c >= g->w || !g->valid[r * g->w + c])
        return -1;
    return r * g->w + c;
}

static inline int same_label(const Grid *g, Py_ssize_t p, Py_ssize_t q)
{
    return g->labels == NULL || g->labels[p] == g->labels[q];
}

/* The first slot of corner (i, j) holding the label of slot t's pixel p:
 * the slot that owns their shared corner vertex. */
static inline int owner_slot(const Grid *g, Py_ssize_t i, Py_ssize_t j, int t,
                             Py_ssize_t p)
{
    for (int s = 0; s < t; s++) {
        Py_ssize_t q = slot_pixel(g, i, j, s);
        if (q >= 0 && same_label(g, p, q))
            return s;
    }
    return t;
}

/* The corner vertex owned by slot o of corner (i, j), whose pixel is p:
 * the mean of the points of the corner's pixels of p's label. The sums run
 * in the order the array code summed them, slots 2, 3, 0, 1 for one label
 * (a shifted accumulation) and 0..3 with labels, so that the vertex is the
 * same double. */
static void corner_point(const Grid *g, Py_ssize_t i, Py_ssize_t j,
                         Py_ssize_t p, double *out)
{
    static const int ONE[4] = {2, 3, 0, 1}, LAB[4] = {0, 1, 2, 3};
    const int *order = g->labels == NULL ? ONE : LAB;
    double sx = 0.0, sy = 0.0, sz = 0.0;
    int n = 0;
    for (int u = 0; u < 4; u++) {
        Py_ssize_t q = slot_pixel(g, i, j, order[u]);
        if (q < 0 || !same_label(g, p, q))
            continue;
        sx += g->pts[3 * q];
        sy += g->pts[3 * q + 1];
        sz += g->pts[3 * q + 2];
        n++;
    }
    out[0] = sx / n;
    out[1] = sy / n;
    out[2] = sz / n;
}

/* Exclusive prefix sum of n counts in place; returns the total. */
static int64_t prefix(int64_t *a, Py_ssize_t n)
{
    int64_t total = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t c = a[i];
        a[i] = total;
        total += c;
    }
    return total;
}

static PyObject *new_bytes(Py_ssize_t n)
{
    return PyByteArray_FromStringAndSize(NULL, n > 0 ? n : 0);
}

/* centre_front(points, valid, labels, rel, keep, cid, mid) -> (vertices,
 * faces): the front surface of a centre-sampled grid (h, w). points (h, w,
 * 3) float64, valid (h, w) bool, labels (h, w) int64 or None (one label),
 * rel the degeneracy threshold. Fills keep (h, w, 4) bool (triangle k of
 * pixel (r, c) is kept), cid (h, w, 4) and mid (h, w) int64 (vertex ids of
 * the pixel's corners and middle; -1 where no kept triangle uses them);
 * keep, cid and mid all None: none is filled (a surface without a back
 * needs none of them, and cid and mid are 80 bytes a pixel of fresh
 * memory). Returns bytearrays of the vertices (V, 3) float64, each used by
 * a kept triangle, and the faces (F, 3) int32 (the mesh's own type), cell
 * by cell, k = 0..3. */
PyObject *k_centre_front(PyObject *self, PyObject *args)
{
    static const char *fn = "centre_front";
    PyObject *o[7];
    double rel;
    Arr a[6] = {0};
    PyObject *ret = NULL, *vb = NULL, *fb = NULL;
    int64_t *rowf = NULL, *rowm = NULL, *rowc = NULL;
    int32_t *ids = NULL;
    unsigned char *own_keep = NULL;
    if (!PyArg_ParseTuple(args, "OOOdOOO:centre_front", &o[0], &o[1], &o[2],
                          &rel, &o[3], &o[4], &o[5]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    if (arr_get(o[1], fn, "valid", E_BOOL, 0, 2, s2, &a[1]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t sp[] = {h, w, 3}, shw[] = {h, w}, s4[] = {h, w, 4};
    /* The grids: all three or none */
    const int grids = o[3] != Py_None;
    if (grids != (o[4] != Py_None) || grids != (o[5] != Py_None)) {
        PyErr_Format(PyExc_TypeError, "%s: give keep, cid and mid, or none",
                     fn);
        goto done;
    }
    if (arr_get(o[0], fn, "points", E_F64, 0, 3, sp, &a[0]) < 0 ||
        (o[2] != Py_None &&
         arr_get(o[2], fn, "labels", E_I64, 0, 2, shw, &a[2]) < 0) ||
        (grids && (arr_get(o[3], fn, "keep", E_BOOL, 1, 3, s4, &a[3]) < 0 ||
                   arr_get(o[4], fn, "cid", E_I64, 1, 3, s4, &a[4]) < 0 ||
                   arr_get(o[5], fn, "mid", E_I64, 1, 2, shw, &a[5]) < 0)))
        goto done;
    Grid g = {DATA(a[0], double), DATA(a[1], unsigned char),
              o[2] == Py_None ? NULL : DATA(a[2], int64_t), h, w};
    if (!grids)
        own_keep = malloc((size_t)(h * w > 0 ? h * w : 1) * 4);
    unsigned char *keep = grids ? DATA(a[3], unsigned char) : own_keep;
    int64_t *cid = grids ? DATA(a[4], int64_t) : NULL;
    int64_t *mid = grids ? DATA(a[5], int64_t) : NULL;
    Py_ssize_t h1 = h + 1, w1 = w + 1;
    rowf = calloc(h + 1, sizeof *rowf);
    rowm = calloc(h + 1, sizeof *rowm);
    rowc = calloc(h1 + 1, sizeof *rowc);
    /* Corner slots' flags, then ids: int32, as the faces (the total is
     * checked against INT32_MAX before the first id is given) */
    ids = malloc((size_t)h1 * w1 * 4 * sizeof *ids);
    if (rowf == NULL || rowm == NULL || rowc == NULL || ids == NULL ||
        keep == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int64_t nf, nm, nc;
    Py_BEGIN_ALLOW_THREADS
    /* Which triangles are kept, counted per row */
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            Py_ssize_t p = r * w + c;
            unsigned char *kp = keep + 4 * p;
            if (!g.valid[p]) {
                kp[0] = kp[1] = kp[2] = kp[3] = 0;
                continue;
            }
            double cp[4][3];
            for (int k = 0; k < 4; k++)
                corner_point(&g, r + SR[k], c + SC[k], p, cp[k]);
            int any = 0;
            for (int k = 0; k < 4; k++) {
                kp[k] = (unsigned char)proper_triangle(g.pts + 3 * p, cp[k],
                                               cp[(k + 1) % 4], rel);
                rowf[r] += kp[k];
                any |= kp[k];
            }
            rowm[r] += any;
        }
    }
    /* Corner vertices in use: an owning slot whose label's pixels around
     * the corner keep a triangle on it (triangles k - 1 and k of a pixel
     * meet at its corner k) */
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t i = 0; i < h1; i++) {
        for (Py_ssize_t j = 0; j < w1; j++) {
            int32_t *slot = ids + 4 * (i * w1 + j);
            for (int s = 0; s < 4; s++) {
                slot[s] = 0;
                Py_ssize_t p = slot_pixel(&g, i, j, s);
                if (p < 0 || owner_slot(&g, i, j, s, p) != s)
                    continue;
                for (int t = s; t < 4 && !slot[s]; t++) {
                    Py_ssize_t q = slot_pixel(&g, i, j, t);
                    if (q < 0 || !same_label(&g, p, q))
                        continue;
                    int k = (t + 2) % 4;
                    slot[s] = keep[4 * q + k] || keep[4 * q + (k + 3) % 4];
                }
                rowc[i] += slot[s];
            }
        }
    }
    nc = prefix(rowc, h1);
    nm = prefix(rowm, h);
    nf = prefix(rowf, h);
    Py_END_ALLOW_THREADS
    if (nc + nm > INT32_MAX) {
        PyErr_Format(PyExc_MemoryError,
                     "%s: %lld vertices are more than 32-bit face ids hold", fn,
                     (long long)(nc + nm));
        goto done;
    }
    vb = new_bytes((nc + nm) * 3 * (Py_ssize_t)sizeof(double));
    fb = new_bytes(nf * 3 * (Py_ssize_t)sizeof(int32_t));
    if (vb == NULL || fb == NULL)
        goto done;
    double *vert = (double *)PyByteArray_AS_STRING(vb);
    int32_t *faces = (int32_t *)PyByteArray_AS_STRING(fb);
    Py_BEGIN_ALLOW_THREADS
    /* Corner ids row-major with their slots, and their points */
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t i = 0; i < h1; i++) {
        int64_t next = rowc[i];
        for (Py_ssize_t j = 0; j < w1; j++) {
            int32_t *slot = ids + 4 * (i * w1 + j);
            for (int s = 0; s < 4; s++) {
                if (!slot[s]) {
                    slot[s] = -1;
                    continue;
                }
                slot[s] = (int32_t)next;
                corner_point(&g, i, j, slot_pixel(&g, i, j, s), vert + 3 * next);
                next++;
            }
        }
    }
    /* Middle ids after the corners, each pixel's corner ids and its faces */
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        int64_t nextm = nc + rowm[r], nextf = rowf[r];
        for (Py_ssize_t c = 0; c < w; c++) {
            Py_ssize_t p = r * w + c;
            const unsigned char *kp = keep + 4 * p;
            int64_t own[4];
            int64_t *cp = cid != NULL ? cid + 4 * p : own;
            if (!g.valid[p]) {
                if (cid != NULL) {
                    cp[0] = cp[1] = cp[2] = cp[3] = -1;
                    mid[p] = -1;
                }
                continue;
            }
            if (!(kp[0] | kp[1] | kp[2] | kp[3]) && cid == NULL)
                continue; /* no face, and no grid to fill */
            for (int k = 0; k < 4; k++) {
                Py_ssize_t i = r + SR[k], j = c + SC[k];
                int t = (k + 2) % 4;
                cp[k] = ids[4 * (i * w1 + j) + owner_slot(&g, i, j, t, p)];
            }
            if (!(kp[0] | kp[1] | kp[2] | kp[3])) {
                mid[p] = -1;
                continue;
            }
            const int64_t m = nextm;
            if (mid != NULL)
                mid[p] = m;
            for (int u = 0; u < 3; u++)
                vert[3 * m + u] = g.pts[3 * p + u];
            nextm++;
            for (int k = 0; k < 4; k++) {
                if (!kp[k])
                    continue;
                faces[3 * nextf] = (int32_t)cp[k];
                faces[3 * nextf + 1] = (int32_t)cp[(k + 1) % 4];
                faces[3 * nextf + 2] = (int32_t)m;
                nextf++;
            }
        }
    }
    Py_END_ALLOW_THREADS
    ret = Py_BuildValue("(OO)", vb, fb);
done:
    Py_XDECREF(vb);
    Py_XDECREF(fb);
    free(rowf);
    free(rowm);
    free(rowc);
    free(ids);
    free(own_keep);
    arr_release(a, 6);
    return ret;
}

/* The twelve kinds of silhouette edge of boundary_edges, in their order:
 * outer edge k of a cell not matched by edge k + 2 of the cell across it
 * (k = 0..3), then for each corner k the spoke of triangle k without
 * triangle k - 1 and the spoke of triangle k - 1 without triangle k. */
static int edge_of(const int64_t *cid, const int64_t *mid,
                   const unsigned char *sel, Py_ssize_t h, Py_ssize_t w,
                   Py_ssize_t r, Py_ssize_t c, int kind, int64_t *e)
{
    static const int DR[4] = {-1, 0, 1, 0}, DC[4] = {0, 1, 0, -1};
    Py_ssize_t p = r * w + c;
    const unsigned char *kp = sel + 4 * p;
    const int64_t *t = cid + 4 * p;
    if (kind < 4) {
        int k = kind, j = (k + 2) % 4;
        if (!kp[k])
            return 0;
        Py_ssize_t rr = r + DR[k], cc = c + DC[k];
        if (rr >= 0 && rr < h && cc >= 0 && cc < w) {
            Py_ssize_t q = rr * w + cc;
            /* shared: the neighbour keeps its triangle j with the same two
             * corners, in the opposite direction */
            if (sel[4 * q + j] && cid[4 * q + j] == t[(k + 1) % 4] &&
                cid[4 * q + (j + 1) % 4] == t[k])
                return 0;
        }
        e[0] = t[k];
        e[1] = t[(k + 1) % 4];
        return 1;
    }
    int k = (kind - 4) / 2, pk = (k + 3) % 4;
    if ((kind - 4) % 2 == 0) {
        if (!(kp[k] && !kp[pk]))
            return 0;
        e[0] = mid[p];
        e[1] = t[k];
        return 1;
    }
    if (!(kp[pk] && !kp[k]))
        return 0;
    e[0] = t[(pk + 1) % 4];
    e[1] = mid[p];
    return 1;
}

/* Whether pixel p keeps any selected triangle: every kind of edge of
 * edge_of belongs to one of its own, so a pixel without gives none. */
static inline int any_selected(const unsigned char *sel, Py_ssize_t p)
{
    const unsigned char *kp = sel + 4 * p;
    return kp[0] | kp[1] | kp[2] | kp[3];
}

/* boundary_edges(cid, mid, sel) -> bytearray of (n, 2) int64: the edges of
 * the selected triangles (sel (h, w, 4) bool) that no other selected
 * triangle shares, found on the cell grid (no edge sort), grouped by kind
 * (edge_of) and row-major within a kind. */
PyObject *k_boundary_edges(PyObject *self, PyObject *args)
{
    static const char *fn = "boundary_edges";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL, *eb = NULL;
    int64_t *rows = NULL;
    if (!PyArg_ParseTuple(args, "OOO:boundary_edges", &o[0], &o[1], &o[2]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    if (arr_get(o[1], fn, "mid", E_I64, 0, 2, s2, &a[1]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t s4[] = {h, w, 4};
    if (arr_get(o[0], fn, "cid", E_I64, 0, 3, s4, &a[0]) < 0 ||
        arr_get(o[2], fn, "sel", E_BOOL, 0, 3, s4, &a[2]) < 0)
        goto done;
    const int64_t *cid = DATA(a[0], int64_t), *mid = DATA(a[1], int64_t);
    const unsigned char *sel = DATA(a[2], unsigned char);
    /* rows[kind * h + r]: edges of that kind in row r, then their offsets */
    Py_ssize_t nrow = 12 * h;
    rows = calloc(nrow + 1, sizeof *rows);
    if (rows == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int64_t total;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        int64_t e[2];
        for (Py_ssize_t c = 0; c < w; c++) {
            if (!any_selected(sel, r * w + c))
                continue;
            for (int kind = 0; kind < 12; kind++)
                rows[kind * h + r] += edge_of(cid, mid, sel, h, w, r, c, kind, e);
        }
    }
    total = prefix(rows, nrow);
    Py_END_ALLOW_THREADS
    eb = new_bytes(total * 2 * (Py_ssize_t)sizeof(int64_t));
    if (eb == NULL)
        goto done;
    int64_t *edges = (int64_t *)PyByteArray_AS_STRING(eb);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        int64_t next[12];
        for (int kind = 0; kind < 12; kind++)
            next[kind] = rows[kind * h + r];
        for (Py_ssize_t c = 0; c < w; c++) {
            if (!any_selected(sel, r * w + c))
                continue;
            for (int kind = 0; kind < 12; kind++)
                next[kind] += edge_of(cid, mid, sel, h, w, r, c, kind,
                                      edges + 2 * next[kind]);
        }
    }
    Py_END_ALLOW_THREADS
    ret = eb;
    eb = NULL;
done:
    Py_XDECREF(eb);
    free(rows);
    arr_release(a, 3);
    return ret;
}

/* face_bounds(vertices, faces, out): out (2, 3) = the minimum and maximum
 * corner of the vertices (V, 3) that faces (F, 3) int32 use; +inf / -inf
 * when there is no face. Every index is checked. */
PyObject *k_face_bounds(PyObject *self, PyObject *args)
{
    static const char *fn = "face_bounds";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOO:face_bounds", &o[0], &o[1], &o[2]))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3}, so[] = {2, 3};
    if (arr_get(o[0], fn, "vertices", E_F64, 0, 2, sv, &a[0]) < 0 ||
        arr_get(o[1], fn, "faces", E_I32, 0, 2, sv, &a[1]) < 0 ||
        arr_get(o[2], fn, "out", E_F64, 1, 2, so, &a[2]) < 0)
        goto done;
    const double *v = DATA(a[0], double);
    const int32_t *f = DATA(a[1], int32_t);
    double *out = DATA(a[2], double);
    Py_ssize_t nv = LEN(a[0], 0), n = 3 * LEN(a[1], 0);
    int bad = 0;
    double lo[3] = {INFINITY, INFINITY, INFINITY};
    double hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel if (n > PAR_MIN)
    {
        double l[3] = {INFINITY, INFINITY, INFINITY};
        double u[3] = {-INFINITY, -INFINITY, -INFINITY};
        int b = 0;
#pragma omp for schedule(static) nowait
        for (Py_ssize_t i = 0; i < n; i++) {
            int32_t k = f[i];
            if (k < 0 || k >= nv) {
                b = 1;
                continue;
            }
            for (int c = 0; c < 3; c++) {
                double x = v[3 * (Py_ssize_t)k + c];
                l[c] = x < l[c] ? x : l[c];
                u[c] = x > u[c] ? x : u[c];
            }
        }
#pragma omp critical
        {
            bad |= b;
            for (int c = 0; c < 3; c++) {
                lo[c] = l[c] < lo[c] ? l[c] : lo[c];
                hi[c] = u[c] > hi[c] ? u[c] : hi[c];
            }
        }
    }
    Py_END_ALLOW_THREADS
    for (int c = 0; c < 3; c++) {
        out[c] = lo[c];
        out[3 + c] = hi[c];
    }
    if (bad)
        index_error(fn, "faces");
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}
