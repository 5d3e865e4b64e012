/* The copter's stepped flight (sim/simulate.py simulate_items with sim/follower.py's
 * MissionFollower and sim/kinematics.py's step_copter) compiled, for the missions the
 * endless patrol's lap flight makes (planning/lap_flight.py): from rest at the origin,
 * DO_CHANGE_SPEED items and NAV_WAYPOINTs with a position, an altitude and no hold, the
 * straight-line navigator, no disturbance, every step recorded. Anything else returns None
 * and the caller steps the Python follower, which stays the specification: the same float
 * operations in the same order, so the same track bit for bit (tests/test_copter_kernel.py
 * compares the two on every case it flies). sim/copter_kernel.py explains what is left out
 * and why it changes nothing.
 *
 * Written by hand in C, not generated: the follower's AUTO rules for two item kinds and a
 * point mass, and no library flies them. math.hypot is asked of Python (CPython's own
 * correctly-rounded norm, not libm's hypot), as sim/_rover_kernel.c does; everything else
 * is IEEE double arithmetic and libm's sqrt / copysign / fabs, which is what CPython's
 * float operators and math functions call. Built with -ffp-contract=off: no fused
 * multiply-adds, whose single rounding would differ from Python's two.
 *
 * Python semantics kept where C's differ: min(a, b) returns a unless b < a; max(a, b)
 * returns a unless b > a.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "_kernel_buf.h" /* PYMIN, PYMAX, Buf, buf_push, take, call_hypot */

/* target codes (copter_kernel._codes) */
#define T_WAYPOINT 0 /* NAV_WAYPOINT with a position and an altitude, no hold */
#define T_SPEED 1    /* DO_CHANGE_SPEED */

typedef struct {
    PyObject *hypot;
    int failed; /* a Python call raised, or out of memory */
} Ctx;

static double py_hypot(Ctx *c, double a, double b) {
    return c->failed ? 0.0 : call_hypot(c->hypot, a, b, &c->failed);
}

static PyObject *fly(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bcode, bx, by, bz, br, bs;
    double dt, accel, vmax, climb, descent, vaccel, radius_default, cruise;
    long long max_steps;
    Py_ssize_t start;
    Ctx c = {NULL, 0};
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*ddddddddLnO", &bcode, &bx, &by, &bz, &br, &bs,
                          &dt, &accel, &vmax, &climb, &descent, &vaccel, &radius_default,
                          &cruise, &max_steps, &start, &c.hypot))
        return NULL;
    PyObject *result = NULL;
    Buf rt = {0}, rx = {0}, ry = {0}, rz = {0}, ev_seq = {0}, ev_t = {0};
    Py_ssize_t n = bcode.len;
    if (bx.len != n * (Py_ssize_t)sizeof(double) || by.len != bx.len || bz.len != bx.len ||
        br.len != bx.len || bs.len != bx.len) {
        PyErr_SetString(PyExc_ValueError, "target arrays of different lengths");
        goto done;
    }
    const signed char *code = bcode.buf;
    const double *tx = bx.buf, *ty = by.buf, *tz = bz.buf, *tr = br.buf, *ts = bs.buf;
    /* the state (VehicleState from rest at the origin) and the follower's clock */
    double x = 0.0, y = 0.0, z = 0.0, vx = 0.0, vy = 0.0, vz = 0.0, t = 0.0;
    const double dv = accel * dt, dvz = vaccel * dt;
    const double dv2 = dv * dv * (1.0 - 1e-9); /* below it, |e| < dv for certain */
    volatile double two_v = 2.0;
    const double two = two_v;
    double gx = 0.0, gy = 0.0, gz = 0.0, r = 0.0, end_speed = 0.0;
    int finished = 0;
    long long k = 0;
    Py_ssize_t i = start < n ? start : n;

#define RECORD()                                                                        \
    do {                                                                                \
        if (buf_push(&rt, &t, sizeof t) || buf_push(&rx, &x, sizeof x) ||               \
            buf_push(&ry, &y, sizeof y) || buf_push(&rz, &z, sizeof z))                 \
            c.failed = 1;                                                               \
    } while (0)
/* MissionFollower._begin from index i: the DO commands on the way run (and are reported)
 * once the next navigation item is found; none found: the mission is finished, the DO
 * commands on the way unreported (the first ran, which changes nothing after the end). */
#define BEGIN()                                                                         \
    do {                                                                                \
        Py_ssize_t j = i;                                                               \
        while (j < n && code[j] == T_SPEED) j++;                                        \
        if (j >= n) {                                                                   \
            finished = 1;                                                               \
            break;                                                                      \
        }                                                                               \
        for (Py_ssize_t m = i; m < j; m++) {                                            \
            double s = ts[m];                                                           \
            if (s > 0 && isfinite(s)) cruise = PYMIN(s, vmax);                          \
            long long mm = (long long)m;                                                \
            if (buf_push(&ev_seq, &mm, sizeof mm) || buf_push(&ev_t, &t, sizeof t))     \
                c.failed = 1;                                                           \
        }                                                                               \
        i = j;                                                                          \
        gx = tx[i];                                                                     \
        gy = ty[i];                                                                     \
        gz = tz[i];                                                                     \
        r = tr[i] > 0 ? tr[i] : radius_default;                                         \
        /* _corner_speed: turn_speed towards the next waypoint, DO_CHANGE_SPEED skipped */ \
        Py_ssize_t q = i + 1;                                                           \
        while (q < n && code[q] == T_SPEED) q++;                                        \
        end_speed = 0.0;                                                                \
        if (q < n) {                                                                    \
            double ax = gx - x, ay = gy - y, bxx = tx[q] - gx, byy = ty[q] - gy;        \
            double na = py_hypot(&c, ax, ay), nb = py_hypot(&c, bxx, byy);              \
            if (!(na < 1e-9 || nb < 1e-9)) {                                            \
                double cs = (ax * bxx + ay * byy) / (na * nb);                          \
                end_speed = cs > 0.0 ? cruise * cs : 0.0;                               \
            }                                                                           \
        }                                                                               \
    } while (0)

    for (Py_ssize_t m = i; m < n; m++) { /* what this kernel flies; else the Python follower */
        if (code[m] != T_WAYPOINT && code[m] != T_SPEED) {
            Py_INCREF(Py_None);
            result = Py_None;
            goto done;
        }
    }
    RECORD();
    BEGIN();
    while (!finished && k < max_steps && !c.failed) {
        /* MissionFollower.step, phase "goto", the straight-line navigator: aim = goal */
        double dx = gx - x, dy = gy - y;
        double dist = py_hypot(&c, dx, dy);
        /* Mover.move: approach_speed, then step_copter (d: the same hypot as dist) */
        double v2 = end_speed * end_speed + 2.0 * accel * PYMAX(dist, 0.0);
        double want = PYMIN(cruise, sqrt(v2));
        want = PYMAX(0.0, PYMIN(want, vmax));
        double wx, wy;
        if (dist > 1e-9) {
            wx = want * dx / dist;
            wy = want * dy / dist;
        } else {
            wx = wy = 0.0;
        }
        double ex = wx - vx, ey = wy - vy;
        if (ex * ex + ey * ey >= dv2) { /* else |e| < dv: the change is taken whole */
            double e = py_hypot(&c, ex, ey);
            if (e > dv) {
                ex = ex * dv / e;
                ey = ey * dv / e;
            }
        }
        vx += ex;
        vy += ey;
        x += vx * dt;
        y += vy * dt;
        /* (the yaw follows the course: no part of the flight depends on it) */
        double dz = gz - z;
        double vz_want = dz != 0.0 ? copysign(sqrt(2.0 * vaccel * fabs(dz)), dz) : 0.0;
        vz_want = PYMAX(-descent, PYMIN(climb, vz_want));
        vz = vz_want >= vz ? PYMIN(vz + dvz, vz_want) : PYMAX(vz - dvz, vz_want);
        z += vz * dt;
        if (z < 0.0) {
            z = 0.0;
            if (vz < 0.0) vz = 0.0;
        }
        t += dt;
        k++;
        double ddx = gx - x, ddy = gy - y, ddz = gz - z;
        /* (gz - z) ** 2 as CPython's float power computes it: libm's pow of |dz|, an
         * exponent the compiler cannot fold into a product */
        double d2 = ddx * ddx + ddy * ddy + (ddz != 0.0 ? pow(fabs(ddz), two) : 0.0);
        if (d2 <= r * r) { /* reached: reported, then the next item begins */
            long long ii = (long long)i;
            if (buf_push(&ev_seq, &ii, sizeof ii) || buf_push(&ev_t, &t, sizeof t)) c.failed = 1;
            i++;
            BEGIN();
        }
        RECORD();
    }
#undef BEGIN
#undef RECORD
    if (c.failed) {
        if (!PyErr_Occurred()) PyErr_NoMemory();
        goto done;
    }
    result = Py_BuildValue("iNNNNNN", finished, take(&rt), take(&rx), take(&ry), take(&rz),
                           take(&ev_seq), take(&ev_t));
done:;
    Buf *bufs[] = {&rt, &rx, &ry, &rz, &ev_seq, &ev_t};
    for (size_t m = 0; m < sizeof bufs / sizeof bufs[0]; m++) free(bufs[m]->p);
    Py_buffer *views[] = {&bcode, &bx, &by, &bz, &br, &bs};
    for (size_t m = 0; m < sizeof views / sizeof views[0]; m++) PyBuffer_Release(views[m]);
    return result;
}

static PyMethodDef methods[] = {
    {"fly", fly, METH_VARARGS,
     "fly(codes, x, y, z, radius, speed, dt, accel, vmax, climb, descent, vert_accel, "
     "default_radius, cruise, max_steps, start, hypot): the copter flight of simulate_items "
     "as raw arrays (finished, t, x, y, z, event indices, event times), or None for a "
     "mission it does not cover."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_copter_kernel",
    .m_doc = "The copter's stepped flight, compiled (protean_mav.sim.copter_kernel).",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__copter_kernel(void) { return PyModule_Create(&module); }
