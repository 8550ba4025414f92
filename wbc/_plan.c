/* wbc._plan: the plan's per-step arithmetic (wbc.plan.Plan.terms) in compiled code.
 *
 * The same element-wise operations, in the same order, as the numpy lines they stand in for, so the same
 * numbers bit for bit (tests/test_plan.py holds the plan to the tasks' own methods and to the plan's numpy
 * route).  Built without floating-point contraction (setup.py).  The products J q̇ stay numpy's (BLAS), as
 * the tasks compute them.  One call per step: cProfile counts each call, and issue 15's count (<= 25 per
 * iCub step) is what keeps a step's time on a slower interpreter.
 *
 * laws(frames, spec, X, DR, XD, Acc, Kp, T, Kd, V, prior) -> (B, mean) or None
 *     For each (f, rows, i0) of spec: X[i0 + k] = frames[f][0].translation[rows[k]] and
 *     DR[i0 + k] = frames[f][2].vector[rows[k]] (the frame pass's placements and drifts J̇ q̇); then
 *     B = Acc + Kp (T - X) + Kd (V - XD) - DR (Eq. 5's PD law minus the drift, tasks.PDTask's order of
 *     operations), a new array (None when spec is empty).  prior None, or (kp, target, q, kd, qd):
 *     mean = kp (target - q) - kd qd (tasks.PosturePrior's mean), a new array.  None instead of the pair
 *     when B . B or mean . mean (summed in index order) is not below inf: a value is not finite.
 */
#define WBC_MODULE "wbc._plan"
#include "_buffers.h"
#include <math.h>

/* getattr(obj, name) as a 1-D float64 view */
static int attr_vec(PyObject *obj, const char *name, View *v) {
    PyObject *a = PyObject_GetAttrString(obj, name);
    if (!a) return -1;
    int r = view_get(a, v, 1, 0, name);
    Py_DECREF(a); /* the view holds its own reference to the exporting array */
    return r;
}

static PyObject *np_empty; /* numpy.empty, for the new arrays */

static PyObject *new_vec(Py_ssize_t n, double **data) {
    PyObject *a = PyObject_CallFunction(np_empty, "n", n);
    if (!a) return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(a, &b, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
        Py_DECREF(a);
        return NULL;
    }
    *data = (double *)b.buf; /* the array owns its memory: the pointer outlives the buffer view */
    PyBuffer_Release(&b);
    return a;
}

/* the frames' rows into X and DR (spec: (f, rows, i0) per task) */
static int gather(PyObject *frames, PyObject *spec, double *X, double *DR, Py_ssize_t m) {
    const Py_ssize_t ne = PyTuple_GET_SIZE(spec);
    for (Py_ssize_t e = 0; e < ne; e++) {
        PyObject *it = PyTuple_GET_ITEM(spec, e);
        PyObject *rows;
        Py_ssize_t f, i0;
        if (!PyTuple_Check(it)) {
            PyErr_SetString(PyExc_TypeError, WBC_MODULE ": laws: a spec entry is (f, rows, i0)");
            return -1;
        }
        if (!PyArg_ParseTuple(it, "nO!n", &f, &PyTuple_Type, &rows, &i0)) return -1;
        if (f < 0 || f >= PyList_GET_SIZE(frames)) {
            PyErr_SetString(PyExc_IndexError, WBC_MODULE ": laws: frame index out of range");
            return -1;
        }
        PyObject *st = PyList_GET_ITEM(frames, f);
        if (!PyTuple_Check(st) || PyTuple_GET_SIZE(st) != 3) {
            PyErr_SetString(PyExc_TypeError, WBC_MODULE ": laws: a frame state is (placement, J, acceleration)");
            return -1;
        }
        View tr, ac;
        tr.held = ac.held = 0;
        if (attr_vec(PyTuple_GET_ITEM(st, 0), "translation", &tr) < 0
            || attr_vec(PyTuple_GET_ITEM(st, 2), "vector", &ac) < 0) {
            view_release(&tr), view_release(&ac);
            return -1;
        }
        const Py_ssize_t k = PyTuple_GET_SIZE(rows);
        int bad = i0 < 0 || i0 + k > m;
        for (Py_ssize_t j = 0; j < k && !bad; j++) {
            const Py_ssize_t r = PyLong_AsSsize_t(PyTuple_GET_ITEM(rows, j));
            if (r < 0 || r >= tr.rows || r >= ac.rows) {
                bad = 1;
                break;
            }
            X[i0 + j] = AT(tr, r, 0);
            DR[i0 + j] = AT(ac, r, 0);
        }
        view_release(&tr), view_release(&ac);
        if (bad) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_IndexError, WBC_MODULE ": laws: a row out of range");
            return -1;
        }
    }
    return 0;
}

static PyObject *laws(PyObject *self, PyObject *args) {
    PyObject *frames, *spec, *o[8], *prior;
    static const char *names[8] = {"X", "DR", "XD", "Acc", "Kp", "T", "Kd", "V"};
    if (!PyArg_ParseTuple(args, "OO!OOOOOOOOO", &frames, &PyTuple_Type, &spec, &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &prior))
        return NULL;
    View v[8], t, q, qd;
    for (int i = 0; i < 8; i++) v[i].held = 0;
    t.held = q.held = qd.held = 0;
    PyObject *B = NULL, *mean = NULL, *result = NULL;
    int finite = 1;
    if (PyTuple_GET_SIZE(spec) > 0) {
        if (!PyList_Check(frames)) {
            PyErr_SetString(PyExc_TypeError, WBC_MODULE ": laws: frames must be the frame pass's list");
            goto done;
        }
        for (int i = 0; i < 8; i++)
            if (view_get(o[i], &v[i], 1, i < 2, names[i]) < 0) goto done;
        const Py_ssize_t m = v[0].rows;
        for (int i = 1; i < 8; i++)
            if (v[i].rows != m) {
                PyErr_Format(PyExc_ValueError, WBC_MODULE ": laws: %s has %zd entries, X %zd", names[i], v[i].rows, m);
                goto done;
            }
        if (!PyBuffer_IsContiguous(&v[0].buf, 'C') || !PyBuffer_IsContiguous(&v[1].buf, 'C')) {
            PyErr_SetString(PyExc_ValueError, WBC_MODULE ": laws: X and DR must be C-contiguous");
            goto done;
        }
        if (gather(frames, spec, (double *)v[0].buf.buf, (double *)v[1].buf.buf, m) < 0) goto done;
        double *b;
        B = new_vec(m, &b);
        if (!B) goto done;
        double s = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) {
            /* Acc + Kp (T - X) + Kd (V - XD) - DR, left to right as numpy evaluates it */
            const double p = AT(v[4], i, 0) * (AT(v[5], i, 0) - AT(v[0], i, 0));
            const double d = AT(v[6], i, 0) * (AT(v[7], i, 0) - AT(v[2], i, 0));
            b[i] = ((AT(v[3], i, 0) + p) + d) - AT(v[1], i, 0);
            s += b[i] * b[i];
        }
        finite = s < INFINITY;
    }
    if (finite && prior != Py_None) {
        PyObject *to, *qo, *qdo;
        double kp, kd;
        if (!PyTuple_Check(prior)) {
            PyErr_SetString(PyExc_TypeError, WBC_MODULE ": laws: prior is None or (kp, target, q, kd, qd)");
            goto done;
        }
        if (!PyArg_ParseTuple(prior, "dOOdO", &kp, &to, &qo, &kd, &qdo)) goto done;
        if (view_get(to, &t, 1, 0, "target") < 0 || view_get(qo, &q, 1, 0, "q") < 0
            || view_get(qdo, &qd, 1, 0, "qd") < 0)
            goto done;
        const Py_ssize_t n = t.rows;
        if (q.rows != n || qd.rows != n) {
            PyErr_SetString(PyExc_ValueError, WBC_MODULE ": laws: target, q and qd disagree on n");
            goto done;
        }
        double *mu;
        mean = new_vec(n, &mu);
        if (!mean) goto done;
        double s = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            mu[i] = kp * (AT(t, i, 0) - AT(q, i, 0)) - kd * AT(qd, i, 0);
            s += mu[i] * mu[i];
        }
        finite = s < INFINITY;
    }
    if (!finite) {
        result = Py_None;
        Py_INCREF(result);
    } else {
        result = PyTuple_Pack(2, B ? B : Py_None, mean ? mean : Py_None);
    }
done:
    Py_XDECREF(B);
    Py_XDECREF(mean);
    for (int i = 0; i < 8; i++) view_release(&v[i]);
    view_release(&t), view_release(&q), view_release(&qd);
    return result;
}

static PyMethodDef methods[] = {
    {"laws", laws, METH_VARARGS,
     "laws(frames, spec, X, DR, XD, Acc, Kp, T, Kd, V, prior) -> (B, mean) or None: the plan's gather, PD laws "
     "and posture mean (module source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_plan",
                                    "The plan's per-step arithmetic in compiled code (wbc.plan).", -1, methods};

PyMODINIT_FUNC PyInit__plan(void) {
    PyObject *np = PyImport_ImportModule("numpy");
    if (!np) return NULL;
    np_empty = PyObject_GetAttrString(np, "empty");
    Py_DECREF(np);
    if (!np_empty) return NULL;
    return PyModule_Create(&module);
}
