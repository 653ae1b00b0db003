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

/* Root of i's tree, compressing the path to it. */
static int64_t find(int64_t *parent, int64_t i)
{
    int64_t root = i;
    while (parent[root] != root)
        root = parent[root];
    while (parent[i] != root) {
        int64_t next = parent[i];
        parent[i] = root;
        i = next;
    }
    return root;
}

/* label_segments(valid, labels, out[, connectivity]): 8- (default) or
 * 4-connected components of valid (h, w) within equal labels (union-find);
 * out (int32): 0 where not valid, else 1, 2, ... in order of first
 * appearance (row-major). */
PyObject *k_label_segments(PyObject *self, PyObject *args)
{
    static const char *fn = "label_segments";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    int64_t *parent = NULL;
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
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1), n = h * w;
    const Py_ssize_t shw[] = {h, w};
    if (arr_get(o[1], fn, "labels", E_I64, 0, 2, shw, &a[1]) < 0 ||
        arr_get(o[2], fn, "out", E_I32, 1, 2, shw, &a[2]) < 0)
        goto done;
    parent = malloc((n > 0 ? n : 1) * sizeof *parent);
    ids = calloc(n > 0 ? n : 1, sizeof *ids);
    if (parent == NULL || ids == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const unsigned char *valid = DATA(a[0], unsigned char);
    const int64_t *labels = DATA(a[1], int64_t);
    int32_t *out = DATA(a[2], int32_t);
    Py_BEGIN_ALLOW_THREADS
    /* Neighbours already visited: left, up, then (8-connected) up-left and
     * up-right */
    static const int DR[4] = {0, -1, -1, -1}, DC[4] = {-1, 0, -1, 1};
    const int nk = connectivity == 8 ? 4 : 2;
    for (Py_ssize_t i = 0; i < n; i++)
        parent[i] = i;
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            Py_ssize_t i = r * w + c;
            if (!valid[i])
                continue;
            for (int k = 0; k < nk; k++) {
                Py_ssize_t rr = r + DR[k], cc = c + DC[k];
                if (rr < 0 || cc < 0 || cc >= w)
                    continue;
                Py_ssize_t q = rr * w + cc;
                if (valid[q] && labels[q] == labels[i]) {
                    int64_t ra = find(parent, i), rb = find(parent, q);
                    if (ra != rb) {
                        if (ra > rb)
                            parent[ra] = rb;
                        else
                            parent[rb] = ra;
                    }
                }
            }
        }
    }
    int32_t next = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!valid[i]) {
            out[i] = 0;
            continue;
        }
        int64_t root = find(parent, i);
        if (ids[root] == 0)
            ids[root] = ++next;
        out[i] = ids[root];
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    free(parent);
    free(ids);
    arr_release(a, 3);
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
