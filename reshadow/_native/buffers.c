/* Argument checks at the module's boundary (buffer protocol). */
#include "native.h"

#include <string.h>

static const char *elem_name(enum elem el)
{
    switch (el) {
    case E_F64: return "float64";
    case E_F32: return "float32";
    case E_I64: return "int64";
    case E_I32: return "int32";
    case E_I16: return "int16";
    default: return "bool";
    }
}

/* Whether buffer format `f` with item size `size` is element type `el` in
 * native byte order. */
static int format_is(const char *f, Py_ssize_t size, enum elem el)
{
    if (f == NULL)
        f = "B";
    /* '@' and '=' are native order; '<' is too on a little-endian host */
    if (*f == '@' || *f == '=')
        f++;
#if PY_LITTLE_ENDIAN
    else if (*f == '<')
        f++;
#endif
    if (f[0] == '\0' || f[1] != '\0')
        return 0;
    switch (el) {
    case E_F64: return *f == 'd' && size == 8;
    case E_F32: return *f == 'f' && size == 4;
    /* int64 is 'l' or 'q' depending on the platform's long */
    case E_I64: return (*f == 'l' || *f == 'q') && size == 8;
    case E_I32: return (*f == 'i' || *f == 'l') && size == 4;
    case E_I16: return *f == 'h' && size == 2;
    default: return *f == '?' && size == 1;
    }
}

int arr_get(PyObject *obj, const char *fn, const char *name, enum elem el,
            int out, int ndim, const Py_ssize_t *shape, Arr *a)
{
    a->held = 0;
    if (!PyObject_CheckBuffer(obj)) {
        PyErr_Format(PyExc_TypeError,
                     "%s: `%s` must be a %s array, got %.100s", fn, name,
                     elem_name(el), Py_TYPE(obj)->tp_name);
        return -1;
    }
    /* Strides and format asked for, contiguity and writability checked
     * here: the exporter's own errors would not name the argument */
    if (PyObject_GetBuffer(obj, &a->view, PyBUF_RECORDS_RO) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError,
                     "%s: `%s` does not export a strided buffer", fn, name);
        return -1;
    }
    a->held = 1;
    if (!format_is(a->view.format, a->view.itemsize, el)) {
        PyErr_Format(PyExc_TypeError,
                     "%s: `%s` must be %s, got buffer format '%s'", fn, name,
                     elem_name(el), a->view.format ? a->view.format : "B");
        goto fail;
    }
    if (a->view.ndim != ndim) {
        PyErr_Format(PyExc_ValueError,
                     "%s: `%s` must have %d dimension(s), got %d", fn, name,
                     ndim, a->view.ndim);
        goto fail;
    }
    for (int k = 0; k < ndim; k++) {
        if (shape != NULL && shape[k] != ANY && a->view.shape[k] != shape[k]) {
            PyErr_Format(PyExc_ValueError,
                         "%s: `%s` has length %zd along axis %d, expected %zd",
                         fn, name, a->view.shape[k], k, shape[k]);
            goto fail;
        }
    }
    if (!PyBuffer_IsContiguous(&a->view, 'C')) {
        PyErr_Format(PyExc_ValueError, "%s: `%s` must be C-contiguous", fn,
                     name);
        goto fail;
    }
    if (out && a->view.readonly) {
        PyErr_Format(PyExc_ValueError, "%s: `%s` (an output) is read-only",
                     fn, name);
        goto fail;
    }
    return 0;
fail:
    PyBuffer_Release(&a->view);
    a->held = 0;
    return -1;
}

int arr_dim(const Arr *a, const char *fn, const char *name, int axis,
            Py_ssize_t n)
{
    if (a->view.shape[axis] == n)
        return 0;
    PyErr_Format(PyExc_ValueError,
                 "%s: `%s` has length %zd along axis %d, expected %zd", fn,
                 name, a->view.shape[axis], axis, n);
    return -1;
}

void arr_release(Arr *arrs, int n)
{
    for (int i = 0; i < n; i++) {
        if (arrs[i].held) {
            PyBuffer_Release(&arrs[i].view);
            arrs[i].held = 0;
        }
    }
}

void index_error(const char *fn, const char *name)
{
    PyErr_Format(PyExc_IndexError, "%s: an index of `%s` is out of range", fn,
                 name);
}

int pixel_query_args(PyObject *args, const char *fn, Arr *a, PixelRays *rays,
                     int *planar, Py_ssize_t *h, Py_ssize_t *w, Py_ssize_t *n)
{
    PyObject *o[5];
    char format[64];
    snprintf(format, sizeof format, "OOpOOO:%s", fn);
    if (!PyArg_ParseTuple(args, format, &o[0], &o[1], planar, &o[2], &o[3],
                          &o[4]))
        return -1;
    const Py_ssize_t s2[] = {ANY, ANY}, s1[] = {ANY};
    if (arr_get(o[0], fn, "depth", E_F64, 0, 2, s2, &a[0]) < 0 ||
        arr_get(o[2], fn, "rows", E_I64, 0, 1, s1, &a[1]) < 0)
        return -1;
    *h = LEN(a[0], 0);
    *w = LEN(a[0], 1);
    *n = LEN(a[1], 0);
    const Py_ssize_t sn[] = {*n}, sn3[] = {*n, 3};
    if (pixel_rays_get(o[1], fn, *h, *w, a + 4, rays) < 0 ||
        arr_get(o[3], fn, "cols", E_I64, 0, 1, sn, &a[2]) < 0 ||
        arr_get(o[4], fn, "out", E_F64, 1, 2, sn3, &a[3]) < 0)
        return -1;
    return 0;
}

/* t's arrays from o[0..4] (k0, ku, kv, wc (3,), c (4, 4)) into a[0..4],
 * once the scalars are in t. 0, or -1 with an exception set. */
int pixel_terms(PyObject **o, const char *fn, Arr *a, PixelTerms *t)
{
    if (t->w < 1 || t->h < 1) {
        PyErr_Format(PyExc_ValueError, "%s: a %zd x %zd image", fn, t->w, t->h);
        return -1;
    }
    const Py_ssize_t s3[] = {3}, s44[] = {4, 4};
    if (arr_get(o[0], fn, "k0", E_F64, 0, 1, s3, &a[0]) < 0 ||
        arr_get(o[1], fn, "ku", E_F64, 0, 1, s3, &a[1]) < 0 ||
        arr_get(o[2], fn, "kv", E_F64, 0, 1, s3, &a[2]) < 0 ||
        arr_get(o[3], fn, "wc", E_F64, 0, 1, s3, &a[3]) < 0 ||
        arr_get(o[4], fn, "c", E_F64, 0, 2, s44, &a[4]) < 0)
        return -1;
    t->k0 = DATA(a[0], double);
    t->ku = DATA(a[1], double);
    t->kv = DATA(a[2], double);
    t->wc = DATA(a[3], double);
    t->c = DATA(a[4], double);
    return 0;
}

int pixel_rays_get(PyObject *ob, const char *fn, Py_ssize_t h, Py_ssize_t w,
                   Arr *a, PixelRays *r)
{
    if (!PyTuple_Check(ob) ||
        (PyTuple_GET_SIZE(ob) != 2 && PyTuple_GET_SIZE(ob) != 11)) {
        PyErr_Format(PyExc_TypeError,
                     "%s: `rays` must be (origin, direction) or a camera's "
                     "11 ray terms", fn);
        return -1;
    }
    if (PyTuple_GET_SIZE(ob) == 2) {
        const Py_ssize_t sp[] = {h * w, 3};
        if (arr_get(PyTuple_GET_ITEM(ob, 0), fn, "origin", E_F64, 0, 2, sp,
                    &a[0]) < 0 ||
            arr_get(PyTuple_GET_ITEM(ob, 1), fn, "direction", E_F64, 0, 2, sp,
                    &a[1]) < 0)
            return -1;
        r->o = DATA(a[0], double);
        r->d = DATA(a[1], double);
        r->t.w = w; /* the rows' length, for pixel_ray's index */
        r->t.h = h;
        return 0;
    }
    PixelTerms *t = &r->t;
    r->o = r->d = NULL;
    PyObject *terms[5];
    char format[64];
    snprintf(format, sizeof format, "nndddOOOOOp:%s", fn);
    if (!PyArg_ParseTuple(ob, format, &t->w, &t->h, &t->shift, &t->sx, &t->sy,
                          &terms[0], &terms[1], &terms[2], &terms[3], &terms[4],
                          &t->offset))
        return -1;
    if (t->w != w || t->h != h) {
        PyErr_Format(PyExc_ValueError,
                     "%s: the rays' camera is %zd x %zd, expected %zd x %zd",
                     fn, t->w, t->h, w, h);
        return -1;
    }
    return pixel_terms(terms, fn, a, t);
}
