/* Per-cell kernels of reshadow.surface: triangles, faces, grid normals. */
#include "native.h"

#include <stdlib.h>

/* proper_triangle on vertices o, a, b of `v` (n, 3). */
static inline int proper(const double *v, int64_t o, int64_t a, int64_t b,
                         double rel)
{
    return proper_triangle(v + 3 * o, v + 3 * a, v + 3 * b, rel);
}

/* keep_triangles(vertices, cid, mid, ok, rel, keep): keep[r, c, k] =
 * triangle k of cell (r, c) (corners k, k + 1 and the middle vertex)
 * exists and is not degenerate. */
PyObject *k_keep_triangles(PyObject *self, PyObject *args)
{
    static const char *fn = "keep_triangles";
    PyObject *o[5];
    double rel;
    Arr a[5] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOdO:keep_triangles", &o[0], &o[1], &o[2],
                          &o[3], &rel, &o[4]))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3}, s2[] = {ANY, ANY};
    if (arr_get(o[0], fn, "vertices", E_F64, 0, 2, sv, &a[0]) < 0 ||
        arr_get(o[2], fn, "mid", E_I64, 0, 2, s2, &a[2]) < 0)
        goto done;
    Py_ssize_t nv = LEN(a[0], 0), h = LEN(a[2], 0), w = LEN(a[2], 1);
    const Py_ssize_t s4[] = {h, w, 4}, shw[] = {h, w};
    if (arr_get(o[1], fn, "cid", E_I64, 0, 3, s4, &a[1]) < 0 ||
        arr_get(o[3], fn, "ok", E_BOOL, 0, 2, shw, &a[3]) < 0 ||
        arr_get(o[4], fn, "keep", E_BOOL, 1, 3, s4, &a[4]) < 0)
        goto done;
    const double *v = DATA(a[0], double);
    const int64_t *cid = DATA(a[1], int64_t), *mid = DATA(a[2], int64_t);
    const unsigned char *ok = DATA(a[3], unsigned char);
    unsigned char *keep = DATA(a[4], unsigned char);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            Py_ssize_t cell = r * w + c;
            int64_t m = mid[cell];
            for (int k = 0; k < 4; k++) {
                int64_t ia = cid[4 * cell + k], ib = cid[4 * cell + (k + 1) % 4];
                if (!ok[cell] || ia < 0 || ib < 0 || m < 0) {
                    keep[4 * cell + k] = 0;
                    continue;
                }
                if (ia >= nv || ib >= nv || m >= nv) {
                    bad = 1;
                    keep[4 * cell + k] = 0;
                    continue;
                }
                keep[4 * cell + k] = (unsigned char)proper(v, m, ia, ib, rel);
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "cid`/`mid");
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 5);
    return ret;
}

/* gather_faces(cid, mid, keep, out): the kept triangles as vertex ids
 * (corner k, corner k + 1, middle) into out (F, 3), cell by cell, k = 0..3;
 * F must be the number of kept triangles. */
PyObject *k_gather_faces(PyObject *self, PyObject *args)
{
    static const char *fn = "gather_faces";
    PyObject *o[4];
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOO:gather_faces", &o[0], &o[1], &o[2],
                          &o[3]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY}, sf[] = {ANY, 3};
    if (arr_get(o[1], fn, "mid", E_I64, 0, 2, s2, &a[1]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t s4[] = {h, w, 4};
    if (arr_get(o[0], fn, "cid", E_I64, 0, 3, s4, &a[0]) < 0 ||
        arr_get(o[2], fn, "keep", E_BOOL, 0, 3, s4, &a[2]) < 0 ||
        arr_get(o[3], fn, "out", E_I64, 1, 2, sf, &a[3]) < 0)
        goto done;
    const int64_t *cid = DATA(a[0], int64_t), *mid = DATA(a[1], int64_t);
    const unsigned char *keep = DATA(a[2], unsigned char);
    int64_t *out = DATA(a[3], int64_t);
    Py_ssize_t nf = LEN(a[3], 0), i = 0, total = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t cell = 0; cell < h * w; cell++) {
        for (int k = 0; k < 4; k++) {
            if (!keep[4 * cell + k])
                continue;
            if (i < nf) {
                out[3 * i] = cid[4 * cell + k];
                out[3 * i + 1] = cid[4 * cell + (k + 1) % 4];
                out[3 * i + 2] = mid[cell];
                i++;
            }
            total++;
        }
    }
    Py_END_ALLOW_THREADS
    if (total != nf)
        PyErr_Format(PyExc_ValueError,
                     "%s: `out` has %zd rows, `keep` holds %zd triangles", fn,
                     nf, total);
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}

/* compact(nv, faces, used, out): used (nv,) = vertex referenced by a face;
 * out (int32, faces' shape) = faces (int32 or int64) renumbered over the
 * used vertices. */
PyObject *k_compact(PyObject *self, PyObject *args)
{
    static const char *fn = "compact";
    PyObject *o[3];
    Py_ssize_t nv;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    int64_t *remap = NULL;
    if (!PyArg_ParseTuple(args, "nOOO:compact", &nv, &o[0], &o[1], &o[2]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY};
    /* int32 faces (the mesh's own) as they are, else int64: the int64
     * attempt is made only for a buffer of another item size, so that an
     * int32 array's own fault (its shape, its layout) is the one reported */
    int wide = 0;
    if (arr_get(o[0], fn, "faces", E_I32, 0, 2, s2, &a[0]) < 0) {
        Py_buffer v;
        int four = 0;
        PyObject *et, *ev, *tb;
        PyErr_Fetch(&et, &ev, &tb);
        if (PyObject_GetBuffer(o[0], &v, PyBUF_RECORDS_RO) == 0) {
            four = v.itemsize == 4;
            PyBuffer_Release(&v);
        } else {
            PyErr_Clear();
        }
        if (four) {
            PyErr_Restore(et, ev, tb);
            goto done;
        }
        Py_XDECREF(et);
        Py_XDECREF(ev);
        Py_XDECREF(tb);
        wide = 1;
        if (arr_get(o[0], fn, "faces", E_I64, 0, 2, s2, &a[0]) < 0)
            goto done;
    }
    const Py_ssize_t snv[] = {nv}, sf[] = {LEN(a[0], 0), LEN(a[0], 1)};
    if (arr_get(o[1], fn, "used", E_BOOL, 1, 1, snv, &a[1]) < 0 ||
        arr_get(o[2], fn, "out", E_I32, 1, 2, sf, &a[2]) < 0)
        goto done;
    remap = malloc((nv > 0 ? nv : 1) * sizeof *remap);
    if (remap == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *f64 = wide ? DATA(a[0], int64_t) : NULL;
    const int32_t *f32 = wide ? NULL : DATA(a[0], int32_t);
    unsigned char *used = DATA(a[1], unsigned char);
    int32_t *out = DATA(a[2], int32_t);
    Py_ssize_t n = sf[0] * sf[1];
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < nv; i++)
        used[i] = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const int64_t fi = wide ? f64[i] : f32[i];
        if (fi < 0 || fi >= nv) {
            bad = 1;
            break;
        }
        used[fi] = 1;
    }
    int64_t j = 0;
    for (Py_ssize_t i = 0; i < nv; i++) {
        remap[i] = j;
        j += used[i];
    }
    if (!bad)
        for (Py_ssize_t i = 0; i < n; i++)
            out[i] = (int32_t)remap[wide ? f64[i] : f32[i]];
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "faces");
    else
        RETURN_NONE(ret);
done:
    free(remap);
    arr_release(a, 3);
    return ret;
}

/* nondegenerate(vertices, faces, rel, out): out[f] = face f is finite and
 * its doubled area exceeds rel * (longest edge)^2. */
PyObject *k_nondegenerate(PyObject *self, PyObject *args)
{
    static const char *fn = "nondegenerate";
    PyObject *o[3];
    double rel;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOdO:nondegenerate", &o[0], &o[1], &rel,
                          &o[2]))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3};
    if (arr_get(o[0], fn, "vertices", E_F64, 0, 2, sv, &a[0]) < 0 ||
        arr_get(o[1], fn, "faces", E_I64, 0, 2, sv, &a[1]) < 0)
        goto done;
    Py_ssize_t nv = LEN(a[0], 0), nf = LEN(a[1], 0);
    const Py_ssize_t sn[] = {nf};
    if (arr_get(o[2], fn, "out", E_BOOL, 1, 1, sn, &a[2]) < 0)
        goto done;
    const double *v = DATA(a[0], double);
    const int64_t *f = DATA(a[1], int64_t);
    unsigned char *out = DATA(a[2], unsigned char);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (nf > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t i = 0; i < nf; i++) {
        const int64_t *t = f + 3 * i;
        if (t[0] < 0 || t[0] >= nv || t[1] < 0 || t[1] >= nv || t[2] < 0 ||
            t[2] >= nv) {
            bad = 1;
            out[i] = 0;
            continue;
        }
        out[i] = (unsigned char)proper(v, t[0], t[1], t[2], rel);
    }
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "faces");
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}

/* finite_rows(p, out): out[i] = all three coordinates of p[i] (n, 3) are
 * finite. */
PyObject *k_finite_rows(PyObject *self, PyObject *args)
{
    static const char *fn = "finite_rows";
    PyObject *o[2];
    Arr a[2] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OO:finite_rows", &o[0], &o[1]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, 3};
    if (arr_get(o[0], fn, "p", E_F64, 0, 2, sp, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn[] = {n};
    if (arr_get(o[1], fn, "out", E_BOOL, 1, 1, sn, &a[1]) < 0)
        goto done;
    const double *p = DATA(a[0], double);
    unsigned char *out = DATA(a[1], unsigned char);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++)
        out[i] = isfinite(p[3 * i]) && isfinite(p[3 * i + 1]) &&
                 isfinite(p[3 * i + 2]);
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 2);
    return ret;
}
