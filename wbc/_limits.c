/* wbc._limits: the joint limits on q̈ and the feasibility test of every control step, in compiled code.
 *
 * The same element-wise operations, in the same order, as the numpy code they stand in for
 * (wbc.joint_limits.JointLimits.limits, wbc.problem.Limits.satisfied_by): an element-wise IEEE
 * operation does not depend on its neighbours, so the numbers are those of numpy, bit for bit
 * (tests/test_limits_kernel.py holds the two together).  Built without floating-point contraction
 * (setup.py: -ffp-contract=off), so that a * b + c is never fused into one rounding.  What the numpy
 * code spends is ~20 numpy calls of ~1 us each per step; these loops over n <= ~50 joints cost less
 * than one of them.
 *
 * bounds(q, qd, dt, vlo, vhi, loc, hic, c, acc, lb, ub) -> None
 *     The bounds lb <= q̈ <= ub over the next period dt (s), written into lb and ub (n,):
 *       velocity (vlo, vhi = -v/dt, v/dt; None: off):   lb = vlo - qd/dt,  ub = vhi - qd/dt,
 *         then clipped into [-acc, acc] when acc (n,) is given; velocity off: [-acc, acc] or +-inf;
 *       position (loc, hic = lo c, hi c with c = 1/(h dt); None: off), the damper
 *         s = q c + qd/dt,  lb' = min(max(lb, loc - s), ub),  ub' = max(max(min(ub, hic - s), lb), lb').
 * torque_rows(M, nle, tau, G, h) -> None
 *     G = [M; -M] (2m, n) and h = [tau - nle; tau + nle] (2m,): -tau <= M q̈ + nle <= tau as G q̈ <= h.
 * satisfied(x, lb, ub, Gx, h, rtol) -> bool
 *     With tol = rtol (1 + max |x|): max(lb - x) > tol, max(x - ub) > tol and max(Gx - h) <= tol as
 *     numpy's maxima decide them, NaN included (a NaN in a difference makes its maximum NaN); lb, ub,
 *     Gx and h may be None.
 * active_count(x, lb, ub, Gx, h, rtol) -> int
 *     wbc.solvers.optimality.active_count: with tol = rtol (1 + max |x|), the entries with x - lb <= tol,
 *     ub - x <= tol and h - Gx <= tol (1 + max |h|).
 * limit_rows(x0, lb, ub, N, GN, Gx0, h, C, lo, hi) -> m
 *     The rows of wbc.solvers.qp_backends.limits_qp for q̈ = x0 + N y: for each joint whose
 *     lb - x0 or ub - x0 is finite, the row N[i] between them; then the rows GN = G N below
 *     h - Gx0 (above -inf).  Written into C (>= m rows), lo, hi; returns m.  lb or ub may be None
 *     (not both), GN, Gx0, h all None (no G).
 * qp_violation(x, Cx, lo, hi, lb, ub, Ex, e) -> float
 *     wbc.solvers.qp_backends.QPData.violation, operation for operation (Cx = C x and Ex = E x from
 *     numpy; any of the pairs None).
 */
#define WBC_MODULE "wbc._limits"
#include "_buffers.h"
#include <math.h>

/* np.maximum / np.minimum: a NaN on either side propagates, and a tie (+0 against -0) gives the second
 * operand, as numpy's loops do on x86-64 (its SIMD paths may give either sign of zero elsewhere) */
static inline double vmax(double a, double b) { return (a > b || a != a) ? a : b; }
static inline double vmin(double a, double b) { return (a < b || a != a) ? a : b; }

/* an optional 1-D input of n entries (None: *present = 0) */
static int opt_vec(PyObject *o, View *v, Py_ssize_t n, const char *what, int *present) {
    v->held = 0;
    *present = o != Py_None;
    if (!*present) return 0;
    if (view_get(o, v, 1, 0, what) < 0) return -1;
    if (v->rows != n) {
        PyErr_Format(PyExc_ValueError, WBC_MODULE ": %s has %zd entries, expected %zd", what, v->rows, n);
        return -1;
    }
    return 0;
}

static int out_vec(PyObject *o, View *v, Py_ssize_t n, const char *what) {
    if (view_get(o, v, 1, 1, what) < 0) return -1;
    if (v->rows != n || !PyBuffer_IsContiguous(&v->buf, 'C')) {
        PyErr_Format(PyExc_ValueError, WBC_MODULE ": %s must be a C-contiguous array of %zd entries", what, n);
        return -1;
    }
    return 0;
}

#define V1(v, i) AT(v, i, 0)

static PyObject *bounds(PyObject *self, PyObject *args) {
    PyObject *qo, *qdo, *vloo, *vhio, *loco, *hico, *acco, *lbo, *ubo;
    double dt, c;
    if (!PyArg_ParseTuple(args, "OOdOOOOdOOO", &qo, &qdo, &dt, &vloo, &vhio, &loco, &hico, &c, &acco, &lbo, &ubo))
        return NULL;
    View q, qd, vlo, vhi, loc, hic, acc, lbv, ubv;
    q.held = qd.held = vlo.held = vhi.held = loc.held = hic.held = acc.held = lbv.held = ubv.held = 0;
    PyObject *result = NULL;
    int qd_p, velocity, vhi_p, position, hic_p, has_acc;
    if (view_get(qo, &q, 1, 0, "q") < 0) goto done;
    const Py_ssize_t n = q.rows;
    if (opt_vec(qdo, &qd, n, "qd", &qd_p) < 0 || opt_vec(vloo, &vlo, n, "vlo", &velocity) < 0
        || opt_vec(vhio, &vhi, n, "vhi", &vhi_p) < 0 || opt_vec(loco, &loc, n, "loc", &position) < 0
        || opt_vec(hico, &hic, n, "hic", &hic_p) < 0 || opt_vec(acco, &acc, n, "acc", &has_acc) < 0
        || out_vec(lbo, &lbv, n, "lb") < 0 || out_vec(ubo, &ubv, n, "ub") < 0)
        goto done;
    if (!qd_p || velocity != vhi_p || position != hic_p) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": qd is required; vlo/vhi and loc/hic come in pairs");
        goto done;
    }
    double *lb = (double *)lbv.buf.buf, *ub = (double *)ubv.buf.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double qdt = V1(qd, i) / dt;
        double l, u;
        if (velocity) {
            l = V1(vlo, i) - qdt;
            u = V1(vhi, i) - qdt;
            if (has_acc) {
                const double a = V1(acc, i);
                l = vmin(vmax(l, -a), a);
                u = vmin(vmax(u, -a), a);
            }
        } else if (has_acc) {
            l = -V1(acc, i);
            u = V1(acc, i);
        } else {
            l = -INFINITY;
            u = INFINITY;
        }
        if (position) {
            const double s = V1(q, i) * c + qdt;
            const double pl = vmin(vmax(l, V1(loc, i) - s), u);
            const double pu = vmax(vmin(u, V1(hic, i) - s), l);
            l = pl;
            u = vmax(pu, pl);
        }
        lb[i] = l;
        ub[i] = u;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    view_release(&q), view_release(&qd), view_release(&vlo), view_release(&vhi), view_release(&loc);
    view_release(&hic), view_release(&acc), view_release(&lbv), view_release(&ubv);
    return result;
}

static PyObject *torque_rows(PyObject *self, PyObject *args) {
    PyObject *Mo, *nleo, *tauo, *Go, *ho;
    if (!PyArg_ParseTuple(args, "OOOOO", &Mo, &nleo, &tauo, &Go, &ho)) return NULL;
    View M, nle, tau, G, h;
    M.held = nle.held = tau.held = G.held = h.held = 0;
    PyObject *result = NULL;
    int p1, p2;
    if (view_get(Mo, &M, 2, 0, "M") < 0) goto done;
    const Py_ssize_t m = M.rows, n = M.cols;
    if (opt_vec(nleo, &nle, m, "nle", &p1) < 0 || opt_vec(tauo, &tau, m, "tau", &p2) < 0
        || out_vec(ho, &h, 2 * m, "h") < 0 || view_get(Go, &G, 2, 1, "G") < 0)
        goto done;
    if (!p1 || !p2 || G.rows != 2 * m || G.cols != n || !PyBuffer_IsContiguous(&G.buf, 'C')) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": torque_rows needs nle, tau and a C-contiguous (2m, n) G");
        goto done;
    }
    double *g = (double *)G.buf.buf, *hv = (double *)h.buf.buf;
    for (Py_ssize_t i = 0; i < m; i++) {
        for (Py_ssize_t j = 0; j < n; j++) {
            const double v = AT(M, i, j);
            g[i * n + j] = v;
            g[(m + i) * n + j] = -v;
        }
        hv[i] = V1(tau, i) - V1(nle, i);
        hv[m + i] = V1(tau, i) + V1(nle, i);
    }
    result = Py_None;
    Py_INCREF(result);
done:
    view_release(&M), view_release(&nle), view_release(&tau), view_release(&G), view_release(&h);
    return result;
}

/* What a maximum below reduces: |a[i]|, a[i] - b[i], b[i] - a[i] or |a[i] - b[i]|. */
enum { ABS, A_MINUS_B, B_MINUS_A, ABS_DIFF };

/* The maximum over i < n of the `kind` of a[i] (and b[i]), starting from `initial`: -INFINITY for numpy's
 * maximum.reduce, 0.0 for its max(initial=0.0).  A NaN term is the result, as numpy propagates it. */
static double maximum(const View *a, const View *b, int kind, Py_ssize_t n, double initial) {
    double m = initial;
    for (Py_ssize_t i = 0; i < n; i++) {
        double d;
        switch (kind) {
        case ABS: d = fabs(V1(*a, i)); break;
        case A_MINUS_B: d = V1(*a, i) - V1(*b, i); break;
        case B_MINUS_A: d = V1(*b, i) - V1(*a, i); break;
        default: d = fabs(V1(*a, i) - V1(*b, i)); break;
        }
        if (d != d) return d;
        if (d > m) m = d;
    }
    return m;
}

/* an optional 1-D input of any length (None: not held) */
static int opt_any(PyObject *o, View *v, const char *what) {
    v->held = 0;
    if (o == Py_None) return 0;
    return view_get(o, v, 1, 0, what);
}

/* The arguments (x, lb, ub, Gx, h, rtol) of satisfied and active_count as views: lb, ub of x's length or
 * None, Gx and h of one length or both None.  Every view's `held` is set, whatever the outcome. */
static int point_limits(PyObject *args, View *x, View *lb, View *ub, View *Gx, View *h, double *rtol) {
    PyObject *xo, *lbo, *ubo, *Gxo, *ho;
    int p;
    x->held = lb->held = ub->held = Gx->held = h->held = 0;
    if (!PyArg_ParseTuple(args, "OOOOOd", &xo, &lbo, &ubo, &Gxo, &ho, rtol)) return -1;
    if (view_get(xo, x, 1, 0, "x") < 0 || opt_vec(lbo, lb, x->rows, "lb", &p) < 0
        || opt_vec(ubo, ub, x->rows, "ub", &p) < 0 || opt_any(Gxo, Gx, "Gx") < 0
        || opt_vec(ho, h, Gx->held ? Gx->rows : 0, "h", &p) < 0)
        return -1;
    if (Gx->held != h->held) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": Gx and h come together");
        return -1;
    }
    return 0;
}

static PyObject *satisfied(PyObject *self, PyObject *args) {
    View x, lb, ub, Gx, h;
    double rtol;
    PyObject *result = NULL;
    if (point_limits(args, &x, &lb, &ub, &Gx, &h, &rtol) < 0) goto done;
    const Py_ssize_t n = x.rows;
    int ok = 1;
    if (n > 0) {
        const double tol = rtol * (1.0 + maximum(&x, NULL, ABS, n, -INFINITY));
        if (lb.held && maximum(&lb, &x, A_MINUS_B, n, -INFINITY) > tol) ok = 0;
        else if (ub.held && maximum(&x, &ub, A_MINUS_B, n, -INFINITY) > tol) ok = 0;
        else if (Gx.held && Gx.rows > 0 && !(maximum(&Gx, &h, A_MINUS_B, Gx.rows, -INFINITY) <= tol)) ok = 0;
    }
    result = PyBool_FromLong(ok);
done:
    view_release(&x), view_release(&lb), view_release(&ub), view_release(&Gx), view_release(&h);
    return result;
}

static PyObject *active_count(PyObject *self, PyObject *args) {
    View x, lb, ub, Gx, h;
    double rtol;
    PyObject *result = NULL;
    if (point_limits(args, &x, &lb, &ub, &Gx, &h, &rtol) < 0) goto done;
    const Py_ssize_t n = x.rows;
    const double tol = rtol * (1.0 + maximum(&x, NULL, ABS, n, 0.0));
    long k = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (lb.held && V1(x, i) - V1(lb, i) <= tol) k++;
        if (ub.held && V1(ub, i) - V1(x, i) <= tol) k++;
    }
    if (Gx.held) {
        const double tg = tol * (1.0 + maximum(&h, NULL, ABS, h.rows, 0.0));
        for (Py_ssize_t i = 0; i < Gx.rows; i++)
            if (V1(h, i) - V1(Gx, i) <= tg) k++;
    }
    result = PyLong_FromLong(k);
done:
    view_release(&x), view_release(&lb), view_release(&ub), view_release(&Gx), view_release(&h);
    return result;
}

static PyObject *limit_rows(PyObject *self, PyObject *args) {
    PyObject *x0o, *lbo, *ubo, *No, *GNo, *Gx0o, *ho, *Co, *loo, *hio;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &x0o, &lbo, &ubo, &No, &GNo, &Gx0o, &ho, &Co, &loo, &hio)) return NULL;
    View x0, lb, ub, N, GN, Gx0, h, C, lo, hi;
    x0.held = lb.held = ub.held = N.held = GN.held = Gx0.held = h.held = C.held = lo.held = hi.held = 0;
    PyObject *result = NULL;
    int p;
    if (view_get(x0o, &x0, 1, 0, "x0") < 0 || view_get(No, &N, 2, 0, "N") < 0) goto done;
    const Py_ssize_t n = x0.rows, r = N.cols;
    if (opt_vec(lbo, &lb, n, "lb", &p) < 0 || opt_vec(ubo, &ub, n, "ub", &p) < 0) goto done;
    if (GNo != Py_None && view_get(GNo, &GN, 2, 0, "GN") < 0) goto done;
    const Py_ssize_t mg = GN.held ? GN.rows : 0;
    if (opt_vec(Gx0o, &Gx0, mg, "Gx0", &p) < 0 || opt_vec(ho, &h, mg, "h", &p) < 0) goto done;
    if (N.rows != n || (!lb.held && !ub.held) || (GN.held && (GN.cols != r || !Gx0.held || !h.held))) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": limit_rows: N (n, r), a bound, and G N (mg, r) with G x0 and h");
        goto done;
    }
    if (view_get(Co, &C, 2, 1, "C") < 0 || view_get(loo, &lo, 1, 1, "lo") < 0 || view_get(hio, &hi, 1, 1, "hi") < 0)
        goto done;
    if (C.rows < n + mg || C.cols != r || lo.rows < n + mg || hi.rows < n + mg || !PyBuffer_IsContiguous(&C.buf, 'C')
        || !PyBuffer_IsContiguous(&lo.buf, 'C') || !PyBuffer_IsContiguous(&hi.buf, 'C')) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": limit_rows: C, lo, hi must be C-contiguous with n + mg rows");
        goto done;
    }
    double *c = (double *)C.buf.buf, *l = (double *)lo.buf.buf, *u = (double *)hi.buf.buf;
    Py_ssize_t m = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double a = lb.held ? V1(lb, i) - V1(x0, i) : -INFINITY;
        const double b = ub.held ? V1(ub, i) - V1(x0, i) : INFINITY;
        if (!(isfinite(a) || isfinite(b))) continue;
        for (Py_ssize_t j = 0; j < r; j++) c[m * r + j] = AT(N, i, j);
        l[m] = a;
        u[m] = b;
        m++;
    }
    for (Py_ssize_t i = 0; i < mg; i++, m++) {
        for (Py_ssize_t j = 0; j < r; j++) c[m * r + j] = AT(GN, i, j);
        l[m] = -INFINITY;
        u[m] = V1(h, i) - V1(Gx0, i);
    }
    result = PyLong_FromSsize_t(m);
done:
    view_release(&x0), view_release(&lb), view_release(&ub), view_release(&N), view_release(&GN);
    view_release(&Gx0), view_release(&h), view_release(&C), view_release(&lo), view_release(&hi);
    return result;
}

static PyObject *qp_violation(PyObject *self, PyObject *args) {
    PyObject *xo, *Cxo, *loo, *hio, *lbo, *ubo, *Exo, *eo;
    if (!PyArg_ParseTuple(args, "OOOOOOOO", &xo, &Cxo, &loo, &hio, &lbo, &ubo, &Exo, &eo)) return NULL;
    View x, Cx, lo, hi, lb, ub, Ex, e;
    x.held = Cx.held = lo.held = hi.held = lb.held = ub.held = Ex.held = e.held = 0;
    PyObject *result = NULL;
    int p;
    if (view_get(xo, &x, 1, 0, "x") < 0) goto done;
    const Py_ssize_t n = x.rows;
    if (opt_any(Cxo, &Cx, "Cx") < 0 || opt_any(Exo, &Ex, "Ex") < 0) goto done;
    const Py_ssize_t mc = Cx.held ? Cx.rows : 0, me = Ex.held ? Ex.rows : 0;
    if (opt_vec(loo, &lo, mc, "lo", &p) < 0 || opt_vec(hio, &hi, mc, "hi", &p) < 0
        || opt_vec(lbo, &lb, n, "lb", &p) < 0 || opt_vec(ubo, &ub, n, "ub", &p) < 0
        || opt_vec(eo, &e, me, "e", &p) < 0)
        goto done;
    if (Ex.held != e.held || (Cx.held && !hi.held)) {
        PyErr_SetString(PyExc_ValueError, WBC_MODULE ": qp_violation: Ex with e, Cx with hi");
        goto done;
    }
    double v = 0.0, t; /* Python's max(v, t): t only when t > v (a NaN t leaves v) */
    if (Ex.held) {
        t = maximum(&Ex, &e, ABS_DIFF, me, 0.0) / (1.0 + maximum(&e, NULL, ABS, me, 0.0));
        if (t > v) v = t;
    }
    if (Cx.held) {
        const double scale = 1.0 + maximum(&Cx, NULL, ABS, mc, 0.0);
        t = maximum(&Cx, &hi, A_MINUS_B, mc, 0.0) / scale;
        if (t > v) v = t;
        if (lo.held) {
            t = maximum(&Cx, &lo, B_MINUS_A, mc, 0.0) / scale;
            if (t > v) v = t;
        }
    }
    const double scale = 1.0 + maximum(&x, NULL, ABS, n, 0.0);
    if (lb.held) {
        t = maximum(&x, &lb, B_MINUS_A, n, 0.0) / scale;
        if (t > v) v = t;
    }
    if (ub.held) {
        t = maximum(&x, &ub, A_MINUS_B, n, 0.0) / scale;
        if (t > v) v = t;
    }
    result = PyFloat_FromDouble(v);
done:
    view_release(&x), view_release(&Cx), view_release(&lo), view_release(&hi), view_release(&lb);
    view_release(&ub), view_release(&Ex), view_release(&e);
    return result;
}

static PyMethodDef methods[] = {
    {"bounds", bounds, METH_VARARGS,
     "bounds(q, qd, dt, vlo, vhi, loc, hic, c, acc, lb, ub): the joint bounds on q̈ into lb, ub (module source)."},
    {"torque_rows", torque_rows, METH_VARARGS,
     "torque_rows(M, nle, tau, G, h): G = [M; -M], h = [tau - nle; tau + nle] into G, h."},
    {"satisfied", satisfied, METH_VARARGS,
     "satisfied(x, lb, ub, Gx, h, rtol) -> bool: Limits.satisfied_by's test (module source)."},
    {"active_count", active_count, METH_VARARGS,
     "active_count(x, lb, ub, Gx, h, rtol) -> int: wbc.solvers.optimality.active_count's count."},
    {"limit_rows", limit_rows, METH_VARARGS,
     "limit_rows(x0, lb, ub, N, GN, Gx0, h, C, lo, hi) -> m: limits_qp's rows into C, lo, hi."},
    {"qp_violation", qp_violation, METH_VARARGS,
     "qp_violation(x, Cx, lo, hi, lb, ub, Ex, e) -> float: QPData.violation."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_limits",
                                    "The joint limits on q̈ and the feasibility test in compiled code (wbc.joint_limits, "
                                    "wbc.problem).", -1, methods};

PyMODINIT_FUNC PyInit__limits(void) { return PyModule_Create(&module); }
