/* Labelled grids of reshadow.surface.front: segments, corner vertices. */
#include "native.h"

#include <stdlib.h>

/* Slot s of grid corner (i, j) is pixel (i - 1 + SR[s], j - 1 + SC[s]):
 * the corner order of reshadow.surface (top-left, top-right, bottom-right,
 * bottom-left). */
static const int SR[4] = {0, 0, 1, 1};
static const int SC[4] = {0, 1, 1, 0};

/* label_corners(points, valid, labels, corner_pts, counts, owner):
 * per-label corner vertices of a centre-sampled grid (h, w). For grid
 * corner (i, j) and slot s: owner[i, j, s] is the first slot holding slot
 * s's label (-1: slot s has no valid pixel); the first slot of each label
 * gets the mean of that label's valid pixels around the corner in
 * corner_pts[i, j, s] and their number in counts; other slots get NaN and
 * 0. */
PyObject *k_label_corners(PyObject *self, PyObject *args)
{
    static const char *fn = "label_corners";
    PyObject *o[6];
    Arr a[6] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOO:label_corners", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    if (arr_get(o[1], fn, "valid", E_BOOL, 0, 2, s2, &a[1]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t sp[] = {h, w, 3}, shw[] = {h, w};
    const Py_ssize_t sc[] = {h + 1, w + 1, 4, 3}, s4[] = {h + 1, w + 1, 4};
    if (arr_get(o[0], fn, "points", E_F64, 0, 3, sp, &a[0]) < 0 ||
        arr_get(o[2], fn, "labels", E_I64, 0, 2, shw, &a[2]) < 0 ||
        arr_get(o[3], fn, "corner_pts", E_F64, 1, 4, sc, &a[3]) < 0 ||
        arr_get(o[4], fn, "counts", E_F64, 1, 3, s4, &a[4]) < 0 ||
        arr_get(o[5], fn, "owner", E_I64, 1, 3, s4, &a[5]) < 0)
        goto done;
    const double *pts = DATA(a[0], double);
    const unsigned char *valid = DATA(a[1], unsigned char);
    const int64_t *labels = DATA(a[2], int64_t);
    double *cp = DATA(a[3], double), *counts = DATA(a[4], double);
    int64_t *owner = DATA(a[5], int64_t);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t i = 0; i < h + 1; i++) {
        for (Py_ssize_t j = 0; j < w + 1; j++) {
            int64_t lab[4];
            Py_ssize_t g = 4 * (i * (w + 1) + j);
            for (int s = 0; s < 4; s++) {
                Py_ssize_t r = i - 1 + SR[s], c = j - 1 + SC[s];
                lab[s] = -1;
                if (r >= 0 && r < h && c >= 0 && c < w && valid[r * w + c])
                    lab[s] = labels[r * w + c];
            }
            for (int s = 0; s < 4; s++) {
                counts[g + s] = 0.0;
                for (int k = 0; k < 3; k++)
                    cp[3 * (g + s) + k] = NAN;
                owner[g + s] = -1;
                if (lab[s] < 0)
                    continue;
                int first = s;
                for (int t = 0; t < s; t++) {
                    if (lab[t] == lab[s]) {
                        first = t;
                        break;
                    }
                }
                owner[g + s] = first;
                if (first != s)
                    continue;
                int n = 0;
                double sx = 0.0, sy = 0.0, sz = 0.0;
                for (int t = s; t < 4; t++) {
                    if (lab[t] == lab[s]) {
                        const double *q =
                            pts + 3 * ((i - 1 + SR[t]) * w + (j - 1 + SC[t]));
                        sx += q[0];
                        sy += q[1];
                        sz += q[2];
                        n++;
                    }
                }
                counts[g + s] = n;
                cp[3 * (g + s)] = sx / n;
                cp[3 * (g + s) + 1] = sy / n;
                cp[3 * (g + s) + 2] = sz / n;
            }
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 6);
    return ret;
}

/* Runs of a grid's rows: the maximal stretches of valid pixels of one
 * label, each a node of a union-find joining the runs of adjacent rows that
 * touch (8-connected: also at a corner). A region filling the frame is a
 * few runs a row: the unions cost its runs, not its pixels. */
typedef struct {
    Py_ssize_t n, cap;
    Py_ssize_t *c0, *c1; /* half-open columns [c0, c1) */
    Py_ssize_t *first;   /* first run of each row; first[h] = n */
    Py_ssize_t *parent;
} Runs;

static void runs_free(Runs *R)
{
    free(R->c0);
    free(R->c1);
    free(R->first);
    free(R->parent);
}

/* Union-find root of run i, halving the path on the way. */
static Py_ssize_t run_root(Py_ssize_t *parent, Py_ssize_t i)
{
    while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    return i;
}

/* The runs of valid (h, w) within equal labels (NULL: one label), joined
 * into components; *groups (if not NULL) their number. 0, or -1 when out of
 * memory (R freed). Needs no GIL. */
static int runs_join(Runs *R, const unsigned char *v, const int64_t *labels,
                     Py_ssize_t h, Py_ssize_t w, int connectivity,
                     Py_ssize_t *groups)
{
    R->n = 0;
    R->cap = 1024;
    R->c0 = malloc(R->cap * sizeof *R->c0);
    R->c1 = malloc(R->cap * sizeof *R->c1);
    R->first = malloc((h + 1) * sizeof *R->first);
    R->parent = NULL;
    if (R->c0 == NULL || R->c1 == NULL || R->first == NULL)
        goto oom;
    for (Py_ssize_t r = 0; r < h; r++) {
        R->first[r] = R->n;
        const unsigned char *row = v + r * w;
        const int64_t *lab = labels == NULL ? NULL : labels + r * w;
        for (Py_ssize_t c = 0; c < w;) {
            if (!row[c]) {
                c++;
                continue;
            }
            Py_ssize_t e = c + 1;
            while (e < w && row[e] && (lab == NULL || lab[e] == lab[c]))
                e++;
            if (R->n == R->cap) {
                R->cap *= 2;
                Py_ssize_t *n0 = realloc(R->c0, R->cap * sizeof *R->c0);
                if (n0 != NULL)
                    R->c0 = n0;
                Py_ssize_t *n1 = realloc(R->c1, R->cap * sizeof *R->c1);
                if (n1 != NULL)
                    R->c1 = n1;
                if (n0 == NULL || n1 == NULL)
                    goto oom;
            }
            R->c0[R->n] = c;
            R->c1[R->n] = e;
            R->n++;
            c = e;
        }
    }
    R->first[h] = R->n;
    R->parent = malloc((R->n > 0 ? R->n : 1) * sizeof *R->parent);
    if (R->parent == NULL)
        goto oom;
    Py_ssize_t *parent = R->parent;
    for (Py_ssize_t i = 0; i < R->n; i++)
        parent[i] = i;
    /* 8-connected runs also touch at a corner: one column of slack */
    const Py_ssize_t slack = connectivity == 8 ? 1 : 0;
    Py_ssize_t left = R->n;
    for (Py_ssize_t r = 1; r < h; r++) {
        /* Each run of row r against the runs of row r - 1 it touches: from
         * the first that ends late enough (runs of a row are in column
         * order, and one label apiece: neighbouring runs may meet without
         * a gap) to the last that starts early enough */
        Py_ssize_t i0 = R->first[r - 1];
        const Py_ssize_t ie = R->first[r];
        for (Py_ssize_t j = R->first[r]; j < R->first[r + 1]; j++) {
            const Py_ssize_t b0 = R->c0[j], b1 = R->c1[j];
            while (i0 < ie && R->c1[i0] + slack <= b0)
                i0++;
            for (Py_ssize_t i = i0; i < ie && R->c0[i] < b1 + slack; i++) {
                /* Touching runs join where a touching pixel pair shares a
                 * label: each run is one label, so its first pixels say */
                if (labels != NULL &&
                    labels[(r - 1) * w + R->c0[i]] != labels[r * w + b0])
                    continue;
                Py_ssize_t ri = run_root(parent, i), rj = run_root(parent, j);
                if (ri != rj) {
                    /* the earlier run roots its component */
                    if (ri < rj)
                        parent[rj] = ri;
                    else
                        parent[ri] = rj;
                    left--;
                }
            }
        }
    }
    if (groups != NULL)
        *groups = left;
    return 0;
oom:
    runs_free(R);
    return -1;
}

/* label_segments(valid, labels, out[, connectivity]): 8- (default) or
 * 4-connected components of valid (h, w) within equal labels (None: one
 * label), from the rows' runs (runs_join); out (int32): 0 where not valid,
 * else 1, 2, ... in order of first appearance (row-major). */
PyObject *k_label_segments(PyObject *self, PyObject *args)
{
    static const char *fn = "label_segments";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    int32_t *ids = NULL;
    int connectivity = 8;
    if (!PyArg_ParseTuple(args, "OOO|i:label_segments", &o[0], &o[1], &o[2],
                          &connectivity))
        return NULL;
    if (check_connectivity(fn, connectivity) < 0)
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    if (arr_get(o[0], fn, "valid", E_BOOL, 0, 2, s2, &a[0]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const Py_ssize_t shw[] = {h, w};
    if ((o[1] != Py_None &&
         arr_get(o[1], fn, "labels", E_I64, 0, 2, shw, &a[1]) < 0) ||
        arr_get(o[2], fn, "out", E_I32, 1, 2, shw, &a[2]) < 0)
        goto done;
    const unsigned char *valid = DATA(a[0], unsigned char);
    const int64_t *labels = o[1] == Py_None ? NULL : DATA(a[1], int64_t);
    int32_t *out = DATA(a[2], int32_t);
    Runs R;
    int failed;
    Py_BEGIN_ALLOW_THREADS
    failed = runs_join(&R, valid, labels, h, w, connectivity, NULL) < 0;
    if (!failed) {
        ids = calloc(R.n > 0 ? R.n : 1, sizeof *ids);
        failed = ids == NULL;
        if (failed)
            runs_free(&R);
    }
    if (!failed) {
        /* Numbered in order of first appearance: a component's first run
         * in row-major order holds its first pixel */
        int32_t next = 0;
        for (Py_ssize_t i = 0; i < R.n; i++) {
            Py_ssize_t root = run_root(R.parent, i);
            if (ids[root] == 0)
                ids[root] = ++next;
            ids[i] = ids[root];
        }
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
        for (Py_ssize_t r = 0; r < h; r++) {
            int32_t *row = out + r * w;
            Py_ssize_t c = 0;
            for (Py_ssize_t i = R.first[r]; i < R.first[r + 1]; i++) {
                for (; c < R.c0[i]; c++)
                    row[c] = 0;
                for (; c < R.c1[i]; c++)
                    row[c] = ids[i];
            }
            for (; c < w; c++)
                row[c] = 0;
        }
        runs_free(&R);
    }
    Py_END_ALLOW_THREADS
    if (failed)
        PyErr_NoMemory();
    else
        RETURN_NONE(ret);
done:
    free(ids);
    arr_release(a, 3);
    return ret;
}

/* several_components(valid, connectivity) -> bool: whether the True pixels
 * of valid (h, w) form more than one 4- or 8-connected component, from the
 * rows' runs (runs_join): the memory is the runs', not a label per pixel. */
PyObject *k_several_components(PyObject *self, PyObject *args)
{
    static const char *fn = "several_components";
    PyObject *ob;
    int connectivity;
    Arr a[1] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "Oi:several_components", &ob, &connectivity))
        return NULL;
    if (check_connectivity(fn, connectivity) < 0)
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob, fn, "valid", E_BOOL, 0, 2, any2, &a[0]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const unsigned char *v = DATA(a[0], unsigned char);
    Runs R;
    Py_ssize_t groups = 0;
    int failed;
    Py_BEGIN_ALLOW_THREADS
    failed = runs_join(&R, v, NULL, h, w, connectivity, &groups) < 0;
    if (!failed)
        runs_free(&R);
    Py_END_ALLOW_THREADS
    if (failed)
        PyErr_NoMemory();
    else
        ret = PyBool_FromLong(groups > 1);
done:
    arr_release(a, 1);
    return ret;
}

/* corner_ids(valid, owner, remap, cid): vertex id of corner k of every
 * valid pixel (centre grid, labels). Corner k of pixel (r, c) is grid
 * corner (r + SR[k], c + SC[k]), where the pixel sits in slot (k + 2) % 4;
 * its vertex is that slot's owner's, remap[4 * corner + owner] (remap:
 * slot -> vertex number). -1 for pixels without depth. */
PyObject *k_corner_ids(PyObject *self, PyObject *args)
{
    static const char *fn = "corner_ids";
    PyObject *o[4];
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOO:corner_ids", &o[0], &o[1], &o[2],
                          &o[3]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    if (arr_get(o[0], fn, "valid", E_BOOL, 0, 2, s2, &a[0]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const Py_ssize_t so[] = {h + 1, w + 1, 4}, sr[] = {ANY};
    const Py_ssize_t sc[] = {h, w, 4};
    if (arr_get(o[1], fn, "owner", E_I64, 0, 3, so, &a[1]) < 0 ||
        arr_get(o[2], fn, "remap", E_I64, 0, 1, sr, &a[2]) < 0 ||
        arr_get(o[3], fn, "cid", E_I64, 1, 3, sc, &a[3]) < 0)
        goto done;
    const unsigned char *valid = DATA(a[0], unsigned char);
    const int64_t *owner = DATA(a[1], int64_t), *remap = DATA(a[2], int64_t);
    int64_t *cid = DATA(a[3], int64_t);
    Py_ssize_t nr = LEN(a[2], 0);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            for (int k = 0; k < 4; k++) {
                int64_t *dst = cid + 4 * (r * w + c) + k;
                if (!valid[r * w + c]) {
                    *dst = -1;
                    continue;
                }
                Py_ssize_t g = (r + SR[k]) * (w + 1) + (c + SC[k]);
                int64_t own = owner[4 * g + (k + 2) % 4];
                int64_t slot = 4 * g + own;
                if (own < 0 || own > 3 || slot >= nr) {
                    bad = 1;
                    *dst = -1;
                    continue;
                }
                *dst = remap[slot];
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "owner`/`remap");
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}
