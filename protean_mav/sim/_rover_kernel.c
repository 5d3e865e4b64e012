/* The rover's closed-form schedule (protean_mav/sim/closed_form.py) compiled: the same
 * discrete system, the same phases, the same float operations in the same order, so that
 * it returns the very arrays the Python module computes, bit for bit (tests/test_closed_form.py
 * compares the two). closed_form.py is the specification and the fallback where this
 * extension is not built; read it for the why of every phase.
 *
 * Written by hand in C, not generated: a few hundred lines of plain double arithmetic, no
 * library does this system, and the build needs only the C compiler setuptools uses. What
 * Python computes with its own algorithms is asked of Python, not re-implemented:
 * math.hypot (CPython's own correctly-rounded norm, not libm's hypot) and the end of a
 * turning arc (closed_form._arc_offset: complex powers and quotients). Everything else is
 * IEEE double arithmetic and libm's atan2 / cos / sin / sqrt / fmod / ceil, which is what
 * CPython's math functions and float operators call. Built with -ffp-contract=off: no fused
 * multiply-adds, whose single rounding would differ from Python's two.
 *
 * Python semantics kept where C's differ: min(a, b) returns a unless b < a; max(a, b)
 * returns a unless b > a; a % b takes the sign of b.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "_kernel_buf.h" /* PYMIN, PYMAX, Buf, buf_push, take, call_hypot */

/* piece kinds, as protean_mav/sim/piecewise.py */
#define POINTS 0
#define LINE 1
#define ARC 2

/* target codes (closed_form._kernel_codes) */
#define T_WAYPOINT 0 /* NAV_WAYPOINT with a position, no hold: flown here */
#define T_SPEED 1    /* DO_CHANGE_SPEED */
#define T_HOLD 2     /* NAV_WAYPOINT with a position and a hold: a next waypoint, not flown here */
#define T_OTHER 3

#define PI 3.141592653589793
#define TWO_PI (2.0 * PI)

#define RUN_ERROR (-2)
#define RUN_NONE (-1)

typedef struct {
    double dt, a, dv, mt, vmax, radius, cruise;
    long long max_steps;
    double x, y, yaw, v;
    long long k;
    int open_points;
    double zr[2], zi[2]; /* exp(+1j mt), exp(-1j mt) */
    PyObject *hypot, *arc_offset;
    Buf piece_k0, piece_kind, piece_i, px, py, lines, arcs;
    int failed; /* a Python call raised, or out of memory */
} Flight;

static double pymod(double vx, double wx) {
    double mod = fmod(vx, wx);
    if (mod) {
        if ((wx < 0) != (mod < 0)) mod += wx;
    } else {
        mod = copysign(0.0, wx);
    }
    return mod;
}

static double wrap_pi(double a) { return pymod(a + PI, TWO_PI) - PI; }

static double py_hypot(Flight *f, double a, double b) {
    return call_hypot(f->hypot, a, b, &f->failed);
}

static void push_piece(Flight *f, int kind, long long index) {
    signed char kd = (signed char)kind;
    if (buf_push(&f->piece_k0, &f->k, sizeof f->k) || buf_push(&f->piece_kind, &kd, 1) ||
        buf_push(&f->piece_i, &index, sizeof index))
        f->failed = 1;
}

static void record_step(Flight *f) {
    if (!f->open_points) {
        push_piece(f, POINTS, (long long)(f->px.len / sizeof(double)));
        f->open_points = 1;
    }
    if (buf_push(&f->px, &f->x, sizeof(double)) || buf_push(&f->py, &f->y, sizeof(double)))
        f->failed = 1;
}

static void record_line(Flight *f, double ux, double uy, double v0, double dv) {
    double row[6] = {f->x, f->y, ux, uy, v0, dv};
    push_piece(f, LINE, (long long)(f->lines.len / sizeof row));
    if (buf_push(&f->lines, row, sizeof row)) f->failed = 1;
    f->open_points = 0;
}

static void record_arc(Flight *f, double turn, double v0, double dv) {
    double row[7] = {f->x, f->y, f->yaw, v0, dv, turn, 0.0};
    push_piece(f, ARC, (long long)(f->arcs.len / sizeof row));
    if (buf_push(&f->arcs, row, sizeof row)) f->failed = 1;
    f->open_points = 0;
}

/* _RoverFlight._step */
static void step(Flight *f, double gx, double gy, double e, double err, double dx, double dy) {
    (void)gx;
    (void)gy;
    double x = f->x, y = f->y, yaw = f->yaw, v = f->v;
    double dist = py_hypot(f, dx, dy);
    double want = PYMIN(f->cruise, sqrt(e * e + 2.0 * f->a * dist));
    if (dx != 0.0 || dy != 0.0) {
        double mt = f->mt;
        double turn = err < -mt ? -mt : (err > mt ? mt : err);
        yaw = wrap_pi(yaw + turn);
        double c = cos(err - turn);
        want = PYMAX(0.0, PYMIN(want, f->vmax)) * (c > 0.0 ? c : 0.0);
    } else {
        want = 0.0;
    }
    double dv = f->dv;
    v = want >= v ? PYMIN(v + dv, want) : PYMAX(v - dv, want);
    f->x = x + v * cos(yaw) * f->dt;
    f->y = y + v * sin(yaw) * f->dt;
    f->yaw = yaw;
    f->v = v;
    f->k += 1;
    record_step(f);
}

static long long clamp_int(double g, long long hi) {
    /* max(0, min(int(g), hi)) for a finite g */
    if (!(g < (double)hi)) return hi;
    if (g <= 0.0) return 0;
    return (long long)g;
}

/* _RoverFlight._aligned: 1 inside, 0 ran out before the circle, RUN_NONE, RUN_ERROR */
static int aligned(Flight *f, double gx, double gy, double r, double e) {
    double d0 = py_hypot(f, gx - f->x, gy - f->y);
    if (f->failed) return RUN_ERROR;
    if (d0 <= r) return RUN_NONE;
    double v0 = f->v, dv = f->dv, dt = f->dt, a = f->a, cruise = f->cruise;
    double e2 = e * e;
    double A0 = sqrt(e2 + 2.0 * a * d0);
    if (A0 > cruise) A0 = cruise;
    double inc;
    if (v0 + dv <= A0)
        inc = dv;
    else if (v0 == cruise && A0 == cruise)
        inc = 0.0;
    else if (v0 - dv >= A0 && v0 <= cruise)
        inc = -dv;
    else
        return RUN_NONE;
    double half = 0.5 * inc;
    const long long BIG = 1LL << 40;
    long long n;
    if (inc > 0) {
        double qa = dv * dv + a * dt * dv;
        double qb = 2.0 * v0 * dv + 2.0 * a * dt * v0 - a * dt * dv;
        double qc = v0 * v0 - e2 - 2.0 * a * d0 - 2.0 * a * dt * v0;
        double root = (-qb + sqrt(PYMAX(0.0, qb * qb - 4.0 * qa * qc))) / (2.0 * qa);
        double guess = PYMIN((cruise - v0) / dv, root);
        n = clamp_int(guess, BIG);
        while (n > 0) {
            double vj = v0 + (double)n * inc;
            long long jm = n - 1;
            if (vj <= cruise &&
                vj * vj <= e2 + 2.0 * a * (d0 - dt * ((double)jm * v0 +
                                                      half * (double)jm * (double)(jm + 1))))
                break;
            n -= 1;
        }
        for (;;) {
            double vj = v0 + (double)(n + 1) * inc;
            if (!(vj <= cruise &&
                  vj * vj <= e2 + 2.0 * a * (d0 - dt * ((double)n * v0 +
                                                        half * (double)n * (double)(n + 1)))))
                break;
            n += 1;
        }
    } else if (inc == 0) {
        double c2 = cruise * cruise;
        n = clamp_int(1.0 + (d0 - (c2 - e2) / (2.0 * a)) / (cruise * dt), BIG);
        while (n > 0 && !(e2 + 2.0 * a * (d0 - (double)(n - 1) * cruise * dt) >= c2)) n -= 1;
        while (e2 + 2.0 * a * (d0 - (double)n * cruise * dt) >= c2) n += 1;
    } else {
        n = 1LL << 62;
    }
    if (n < 1) return RUN_NONE;
    double target = d0 - r;
    double jcf;
    if (inc == 0) {
        jcf = target / (dt * v0);
    } else {
        double qb = v0 + half;
        double disc = qb * qb + 2.0 * inc * target / dt;
        jcf = disc >= 0 ? (-qb + sqrt(PYMAX(0.0, disc))) / inc : 1e18;
    }
    long long j;
    if (jcf < 1e18) {
        double c = ceil(jcf);
        j = c < (double)BIG ? (long long)c : BIG;
    } else {
        j = BIG;
    }
    if (j < 1) j = 1;
    while (j > 1 &&
           dt * ((double)(j - 1) * v0 + half * (double)(j - 1) * (double)j) >= target)
        j -= 1;
    while (!(dt * ((double)j * v0 + half * (double)j * (double)(j + 1)) >= target)) j += 1;
    long long jc = j;
    long long steps = PYMIN(PYMIN(n, jc), f->max_steps - f->k);
    if (steps < 1) return RUN_NONE;
    double dist = dt * ((double)steps * v0 + half * (double)steps * (double)(steps + 1));
    int inside = steps == jc && d0 - dist >= -r;
    double ux = (gx - f->x) / d0, uy = (gy - f->y) / d0;
    record_line(f, ux, uy, v0, inc);
    f->x += ux * dist;
    f->y += uy * dist;
    f->yaw = atan2(uy, ux);
    f->v = v0 + (double)steps * inc;
    f->k += steps;
    return f->failed ? RUN_ERROR : inside;
}

/* closed_form._turn_run, the mirror image already taken for a right turn; *inside set */
static long long turn_run(double wr0, double wi0, double zr, double zi, double x, double y,
                          double gx, double gy, double v0, double inc, double dv, double dt,
                          double ee2, double a2, double r2, double cruise, long long left,
                          int *inside) {
    double wr = wr0 * zr - wi0 * zi, wi = wr0 * zi + wi0 * zr;
    double vdt = v0 * dt, idt = inc * dt;
    long long n = 0;
    *inside = 0;
    if (inc != 0) { /* accelerating (inc > 0) or braking: one loop, the rule's end apart */
        const int acc = inc > 0;
        while (n < left) {
            n += 1;
            vdt += idt;
            x += vdt * wr;
            y += vdt * wi;
            double dx = gx - x, dy = gy - y;
            double d2 = dx * dx + dy * dy;
            if (d2 <= r2) {
                *inside = 1;
                return n;
            }
            double pr = wr, pi_ = wi; /* this step's course, then the next one's */
            wr = pr * zr - pi_ * zi;
            wi = pr * zi + pi_ * zr;
            if (wr * dy - wi * dx <= 0.0) return n; /* err <= mt: no longer at the rate limit */
            double cs = wr * dx + wi * dy;         /* D cos(err - turn) */
            if (cs <= 0.0) {
                if (acc) return n; /* wraps, or want = 0 < v + dv */
                if (pr * dy - pi_ * dx < 0.0) return n; /* err beyond pi: wrapped */
                if (v0 + (double)n * inc - dv < 0.0) return n; /* want = 0 */
                continue;
            }
            double dist = sqrt(d2);
            double want = sqrt(ee2 + a2 * dist);
            if (want > cruise) want = cruise;
            if (acc ? v0 + (double)n * inc + dv > want * (cs / dist)
                    : v0 + (double)n * inc - dv < want * (cs / dist))
                return n;
        }
        return n;
    }
    while (n < left) {
        n += 1;
        double pr = wr, pi_ = wi;
        wr = pr * zr - pi_ * zi;
        wi = pr * zi + pi_ * zr;
        double dx = gx - x, dy = gy - y;
        if (dx * dx + dy * dy <= r2) {
            *inside = 1;
            return n;
        }
        if (wr * dy - wi * dx <= 0.0) return n;
        if (wr * dx + wi * dy > 0.0 || pr * dy - pi_ * dx < 0.0) return n;
    }
    return n;
}

/* _RoverFlight._turning */
static int turning(Flight *f, double gx, double gy, double r, double e, double err, double dx,
                   double dy) {
    double mt = f->mt, dv = f->dv, dt = f->dt, a = f->a, cruise = f->cruise, vmax = f->vmax;
    double x = f->x, y = f->y, yaw0 = f->yaw, v0 = f->v;
    double ee2 = e * e, a2 = 2.0 * a;
    double r2 = r * r;
    double sign = err > 0 ? 1.0 : -1.0;
    double turn = sign * mt;
    double dist = py_hypot(f, dx, dy);
    if (f->failed) return RUN_ERROR;
    double want = PYMIN(cruise, sqrt(ee2 + a2 * dist));
    double c = cos(err - turn);
    want = PYMAX(0.0, PYMIN(want, vmax)) * (c > 0.0 ? c : 0.0);
    double inc;
    if (v0 + dv <= want)
        inc = dv;
    else if (v0 - dv >= want)
        inc = -dv;
    else if (v0 == 0.0 && want == 0.0)
        inc = 0.0;
    else
        return RUN_NONE;
    int s = sign > 0 ? 0 : 1;
    double zr = f->zr[s], zi = f->zi[s];
    double wr = cos(yaw0), wi = sin(yaw0);
    int inside;
    long long n;
    if (sign < 0)
        n = turn_run(wr, -wi, zr, -zi, x, -y, gx, -gy, v0, inc, dv, dt, ee2, a2, r2, cruise,
                     f->max_steps - f->k, &inside);
    else
        n = turn_run(wr, wi, zr, zi, x, y, gx, gy, v0, inc, dv, dt, ee2, a2, r2, cruise,
                     f->max_steps - f->k, &inside);
    if (n == 0) return RUN_NONE;
    record_arc(f, turn, v0, inc);
    PyObject *q = PyObject_CallFunction(f->arc_offset, "ddLddddd", zr, zi, n, wr, wi,
                                        v0, inc, dt);
    if (!q) {
        f->failed = 1;
        return RUN_ERROR;
    }
    double qr, qi;
    int ok = PyArg_ParseTuple(q, "dd", &qr, &qi);
    Py_DECREF(q);
    if (!ok) {
        f->failed = 1;
        return RUN_ERROR;
    }
    f->x = f->x + qr;
    f->y = f->y + qi;
    f->yaw = wrap_pi(yaw0 + (double)n * turn);
    f->v = v0 + (double)n * inc;
    f->k += n;
    return f->failed ? RUN_ERROR : inside;
}

/* _RoverFlight._segment: 1 inside, 0 max_steps ran out, -1 error */
static int segment(Flight *f, double gx, double gy, double r, double e) {
    double r2 = r * r;
    while (f->k < f->max_steps) {
        double dx = gx - f->x, dy = gy - f->y;
        double err = 0.0;
        if (dx != 0.0 || dy != 0.0) {
            err = pymod(atan2(dy, dx) - f->yaw + PI, TWO_PI) - PI;
            int run = RUN_NONE;
            if (-1e-9 < err && err < 1e-9)
                run = aligned(f, gx, gy, r, e);
            else if (err > f->mt || err < -f->mt)
                run = turning(f, gx, gy, r, e, err, dx, dy);
            if (run == RUN_ERROR) return -1;
            if (run != RUN_NONE) {
                if (run) return 1;
                continue;
            }
        }
        step(f, gx, gy, e, err, dx, dy);
        if (f->failed) return -1;
        dx = gx - f->x;
        dy = gy - f->y;
        if (dx * dx + dy * dy <= r2) return 1;
    }
    return 0;
}

/* targets.corner_speed */
static double corner(Flight *f, const signed char *code, const double *tx, const double *ty,
                     Py_ssize_t n, Py_ssize_t i) {
    Py_ssize_t j = i + 1;
    while (j < n && code[j] == T_SPEED) j++;
    if (j >= n || (code[j] != T_WAYPOINT && code[j] != T_HOLD)) return 0.0;
    double ax = tx[i] - f->x, ay = ty[i] - f->y;
    double bx = tx[j] - tx[i], by = ty[j] - ty[i];
    double na = py_hypot(f, ax, ay), nb = py_hypot(f, bx, by);
    if (na < 1e-9 || nb < 1e-9) return 0.0;
    double c = (ax * bx + ay * by) / (na * nb);
    return c > 0.0 ? f->cruise * c : 0.0;
}

static void free_flight(Flight *f) {
    Buf *bufs[] = {&f->piece_k0, &f->piece_kind, &f->piece_i, &f->px,
                   &f->py,       &f->lines,      &f->arcs};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++) free(bufs[i]->p);
}

static PyObject *fly(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer bcode, bx, by, br, bs;
    Flight f;
    memset(&f, 0, sizeof f);
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*ddddddLddddnOO", &bcode, &bx, &by, &br, &bs, &f.dt,
                          &f.a, &f.mt, &f.vmax, &f.radius, &f.cruise, &f.max_steps, &f.zr[0],
                          &f.zi[0], &f.zr[1], &f.zi[1], &start, &f.hypot, &f.arc_offset))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t n = bcode.len;
    if (bx.len != n * (Py_ssize_t)sizeof(double) || by.len != bx.len || br.len != bx.len ||
        bs.len != bx.len) {
        PyErr_SetString(PyExc_ValueError, "target arrays of different lengths");
        goto done;
    }
    const signed char *code = bcode.buf;
    const double *tx = bx.buf, *ty = by.buf, *tr = br.buf, *ts = bs.buf;
    f.dv = f.a * f.dt;
    Buf ev_i = {0}, ev_k = {0};
    record_step(&f);
    int finished = 1;
    Py_ssize_t i = start < n ? start : n;
    while (i < n) {
        long long ii = (long long)i;
        if (code[i] == T_SPEED) {
            double s = ts[i];
            if (s > 0 && isfinite(s)) f.cruise = PYMIN(s, f.vmax);
            if (buf_push(&ev_i, &ii, sizeof ii) || buf_push(&ev_k, &f.k, sizeof f.k)) f.failed = 1;
            i++;
            continue;
        }
        if (code[i] != T_WAYPOINT) {
            Py_INCREF(Py_None);
            result = Py_None;
            goto done_events;
        }
        double r = tr[i] > 0 ? tr[i] : f.radius;
        double e = corner(&f, code, tx, ty, n, i);
        if (f.failed) break;
        int rc = segment(&f, tx[i], ty[i], r, e);
        if (rc < 0) break;
        if (rc == 0) {
            finished = 0;
            break;
        }
        if (buf_push(&ev_i, &ii, sizeof ii) || buf_push(&ev_k, &f.k, sizeof f.k)) f.failed = 1;
        i++;
    }
    if (f.failed) {
        if (!PyErr_Occurred()) PyErr_NoMemory();
        goto done_events;
    }
    result = Py_BuildValue("LiNNNNNNNNN", f.k, finished, take(&ev_i), take(&ev_k),
                           take(&f.piece_k0), take(&f.piece_kind), take(&f.piece_i),
                           take(&f.px), take(&f.py), take(&f.lines), take(&f.arcs));
done_events:
    free(ev_i.p);
    free(ev_k.p);
done:
    free_flight(&f);
    PyBuffer_Release(&bcode);
    PyBuffer_Release(&bx);
    PyBuffer_Release(&by);
    PyBuffer_Release(&br);
    PyBuffer_Release(&bs);
    return result;
}

static PyMethodDef methods[] = {
    {"fly", fly, METH_VARARGS,
     "fly(codes, x, y, radius, speed, dt, accel, max_turn, vmax, default_radius, cruise, "
     "max_steps, zr_left, zi_left, zr_right, zi_right, start, hypot, arc_offset): the rover "
     "flight of closed_form._RoverFlight.fly as raw arrays, or None for a mission it does not "
     "cover."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rover_kernel",
                                    "The rover's closed-form schedule, compiled "
                                    "(protean_mav.sim.closed_form).",
                                    -1, methods};

PyMODINIT_FUNC PyInit__rover_kernel(void) { return PyModule_Create(&module); }
