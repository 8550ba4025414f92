/* wbc/_buffers.h: float64 arrays through the buffer protocol, shared by the compiled kernels
 * (wbc._cascade, wbc._limits).  Plain C, no numpy headers.  A View holds one buffer with its shape and
 * strides; WBC_MODULE (defined by the including file) names the module in error messages. */
#ifndef WBC_BUFFERS_H
#define WBC_BUFFERS_H
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#ifndef WBC_MODULE
#error "define WBC_MODULE before including _buffers.h"
#endif

#if defined(_MSC_VER) && !defined(restrict)
#define restrict __restrict /* MSVC's C compiler without /std:c11 */
#endif

typedef struct {
    Py_buffer buf;
    int held;
    Py_ssize_t rows, cols, s0, s1; /* strides in bytes */
} View;

static void view_release(View *v) {
    if (v->held) {
        PyBuffer_Release(&v->buf);
        v->held = 0;
    }
}

/* A float64 array of ndim 1 or 2 through the buffer protocol; `what` names it in errors. */
static int view_get(PyObject *obj, View *v, int ndim, int writable, const char *what) {
    int flags = PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    v->held = 0;
    if (PyObject_GetBuffer(obj, &v->buf, flags) < 0) {
        /* reworded only when obj has no buffer at all; "not writable" (BufferError), MemoryError pass */
        if (PyErr_ExceptionMatches(PyExc_TypeError)) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, WBC_MODULE ": %s must be a float64 array", what);
        }
        return -1;
    }
    v->held = 1;
    const char *f = v->buf.format;
    /* native doubles only: '=' and '@' always, an explicit byte order when it is the host's */
#if PY_LITTLE_ENDIAN
    if (f && (f[0] == '<' || f[0] == '=' || f[0] == '@')) f++;
#else
    if (f && (f[0] == '>' || f[0] == '!' || f[0] == '=' || f[0] == '@')) f++;
#endif
    if (v->buf.itemsize != 8 || !f || strcmp(f, "d") != 0 || v->buf.ndim != ndim) {
        PyErr_Format(PyExc_TypeError, WBC_MODULE ": %s must be a %d-D float64 array", what, ndim);
        view_release(v);
        return -1;
    }
    v->rows = v->buf.shape[0];
    v->s0 = v->buf.strides[0];
    v->cols = ndim == 2 ? v->buf.shape[1] : 1;
    v->s1 = ndim == 2 ? v->buf.strides[1] : 0;
    return 0;
}

#define AT(v, i, j) (*(const double *)((const char *)(v).buf.buf + (i) * (v).s0 + (j) * (v).s1))

#endif /* WBC_BUFFERS_H */
