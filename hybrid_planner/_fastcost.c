/* The search's fitness kernel in C: J and V of a population of tracks in one pass, and the
 * length inside the zones.
 *
 * The same model as CostModel.evaluate_xy (cost.py) and geometry.shapes.length_inside, which
 * stay the reference: tests hold them together on random populations. Fused per track so
 * that no (pop, n, m) temporary is made; the GIL is released while it runs. Only the Python C API and the buffer protocol are
 * used (no numpy headers), so it builds wherever CPython's headers and a C compiler are.
 *
 * threat_cost_violation(pop, x, y, discs, samples, params, out)
 *   x, y     float64 (pop, n+1) C-contiguous node coordinates
 *   discs    float64 (m, 4): cx, cy, R, K
 *   samples  float64 (s,): fractions of each segment where the threat index is sampled
 *   params   float64 (16,): see the P_* indices below
 *   out      float64 (pop, 2), written: J, V (zones excluded; cost.py adds them)
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

enum {
    P_W_LENGTH, P_W_THREAT, P_MIN_SEGMENT, P_MAX_TURN, P_MAX_LENGTH, P_MIN_LENGTH,
    P_LOWER_X, P_LOWER_Y, P_UPPER_X, P_UPPER_Y, P_HAS_HEADING, P_HEADING_X, P_HEADING_Y,
    P_CLAMP_FRACTION, P_REPEATED, P_NODES, P_COUNT
};

static double segment_threat(double ax, double ay, double dx, double dy, const double *discs,
                             Py_ssize_t m, const double *samples, Py_ssize_t s, double clamp)
{
    double bx = ax + dx, by = ay + dy;
    double lo_x = ax < bx ? ax : bx, hi_x = ax < bx ? bx : ax;
    double lo_y = ay < by ? ay : by, hi_y = ay < by ? by : ay;
    double total = 0.0;
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *d = discs + 4 * j;
        double cx = d[0], cy = d[1], r = d[2];
        if (!(lo_x <= cx + r && hi_x >= cx - r && lo_y <= cy + r && hi_y >= cy - r))
            continue;
        double fx = ax - cx, fy = ay - cy;
        double a = dx * dx + dy * dy;
        if (a < 1e-300) a = 1e-300;
        double b = fx * dx + fy * dy;
        double disc = b * b - a * (fx * fx + fy * fy - r * r);
        double root = sqrt(disc > 0.0 ? disc : 0.0);
        double t_out = (root - b) / a, t_in = (-b - root) / a;
        if (t_out > 1.0) t_out = 1.0;
        if (t_in < 0.0) t_in = 0.0;
        double chord = (t_out - t_in) * sqrt(a);
        if (!(chord > 0.0))
            continue;
        double r2 = r * r, clamp2 = (clamp * r) * (clamp * r), index = 0.0;
        for (Py_ssize_t k = 0; k < s; k++) {
            double t = samples[k];
            double px = fx + t * dx, py = fy + t * dy;
            double d2 = px * px + py * py;
            if (d2 <= r2) {
                double q = d2 > clamp2 ? d2 : clamp2;
                index += 1.0 / (q * q);
            }
        }
        total += chord * index * d[3];
    }
    return total;
}

static void one_track(const double *x, const double *y, Py_ssize_t nodes, const double *discs,
                      Py_ssize_t m, const double *samples, Py_ssize_t s, const double *p,
                      double cos_max, double *dirs, Py_ssize_t *next_valid, double *out)
{
    Py_ssize_t n = nodes - 1;
    double length_cost = 0.0, threat = 0.0, total = 0.0, short_sum = 0.0, sharp_sum = 0.0;
    double repeated2 = p[P_REPEATED] * p[P_REPEATED];
    for (Py_ssize_t i = 0; i < n; i++) {
        double dx = x[i + 1] - x[i], dy = y[i + 1] - y[i];
        double l2 = dx * dx + dy * dy, len = sqrt(l2);
        dirs[2 * i] = dx;
        dirs[2 * i + 1] = dy;
        length_cost += l2;
        total += len;
        if (len < p[P_MIN_SEGMENT]) short_sum += p[P_MIN_SEGMENT] - len;
        if (m > 0) threat += segment_threat(x[i], y[i], dx, dy, discs, m, samples, s,
                                            p[P_CLAMP_FRACTION]);
    }
    /* Turn at node i (1..n-1): between the nearest segments with a direction on either side
     * (a repeated node has none), as cost._turns. */
    Py_ssize_t nv = n;
    for (Py_ssize_t i = n - 1; i >= 0; i--) {
        double dx = dirs[2 * i], dy = dirs[2 * i + 1];
        if (dx * dx + dy * dy > repeated2) nv = i;
        next_valid[i] = nv;
    }
    Py_ssize_t last = -1;
    for (Py_ssize_t i = 1; i < n; i++) {
        double pdx = dirs[2 * (i - 1)], pdy = dirs[2 * (i - 1) + 1];
        if (pdx * pdx + pdy * pdy > repeated2) last = i - 1;
        Py_ssize_t after = next_valid[i];
        if (last < 0 || after >= n) continue;
        double ux = dirs[2 * last], uy = dirs[2 * last + 1];
        double vx = dirs[2 * after], vy = dirs[2 * after + 1];
        double dot = ux * vx + uy * vy;
        /* Most turns are well inside the limit: the cosine test (with room for rounding)
         * skips their atan2, which costs as much as the rest of the node. */
        if (dot >= (cos_max + 1e-9) * sqrt((ux * ux + uy * uy) * (vx * vx + vy * vy)))
            continue;
        double turn = fabs(atan2(ux * vy - uy * vx, dot));
        if (turn > p[P_MAX_TURN]) sharp_sum += turn - p[P_MAX_TURN];
    }
    if (p[P_HAS_HEADING] != 0.0 && n > 0) {
        double hx = p[P_HEADING_X], hy = p[P_HEADING_Y], dx = dirs[0], dy = dirs[1];
        double turn = fabs(atan2(hx * dy - hy * dx, hx * dx + hy * dy));
        if (turn > p[P_MAX_TURN]) sharp_sum += turn - p[P_MAX_TURN];
    }
    double min_segment = p[P_MIN_SEGMENT] > 1e-9 ? p[P_MIN_SEGMENT] : 1e-9;
    double v = short_sum / min_segment + sharp_sum / p[P_MAX_TURN];
    if (total > p[P_MAX_LENGTH]) v += (total - p[P_MAX_LENGTH]) / p[P_MAX_LENGTH];
    if (p[P_MIN_LENGTH] > 0.0 && total < p[P_MIN_LENGTH])
        v += (p[P_MIN_LENGTH] - total) / p[P_MIN_LENGTH];
    double span_x = p[P_UPPER_X] - p[P_LOWER_X], span_y = p[P_UPPER_Y] - p[P_LOWER_Y];
    for (Py_ssize_t i = 0; i < nodes; i++) {
        if (x[i] < p[P_LOWER_X]) v += (p[P_LOWER_X] - x[i]) / span_x;
        if (x[i] > p[P_UPPER_X]) v += (x[i] - p[P_UPPER_X]) / span_x;
        if (y[i] < p[P_LOWER_Y]) v += (p[P_LOWER_Y] - y[i]) / span_y;
        if (y[i] > p[P_UPPER_Y]) v += (y[i] - p[P_UPPER_Y]) / span_y;
    }
    out[0] = p[P_W_LENGTH] * length_cost + p[P_W_THREAT] * (threat / 3.0);
    out[1] = v;
}

static int get_buffer(PyObject *obj, Py_buffer *view, int writable, const char *name,
                      Py_ssize_t count)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT |
                           (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    if (view->itemsize != sizeof(double) || view->format == NULL || strcmp(view->format, "d") != 0
        || (count >= 0 && view->len != count * (Py_ssize_t)sizeof(double))) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd contiguous float64 values", name, count);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* zone_length_inside(pop, nodes, x, y, zones, K, margin, grid, cell_start, cell_items, out):
 * per track, the summed length of its segments inside each zone piece grown by margin, as
 * geometry.shapes.length_inside.
 *   zones  float64 (P, 8 + 3K): box xmin ymin xmax ymax (ungrown), holding disc cx cy r,
 *          1 for a disc (then cx cy r in the first three edge slots) or 0 for a polygon,
 *          then K edges nx ny offset (offset +inf for an unused edge)
 *   grid   float64 (6,): x0, y0, cell width, cell height, columns, rows: a uniform grid in
 *          which cell c lists the pieces whose grown box meets it (cell_items[cell_start[c]:
 *          cell_start[c + 1]], int64, ascending), both sides clamped to the grid the same way,
 *          so a segment meets every piece whose box its box meets
 *   out    float64 (pop,), written
 */
static double piece_length(const double *z, Py_ssize_t K, double margin, double ax, double ay,
                           double dx, double dy)
{
    double bx = ax + dx, by = ay + dy;
    double lo_x = ax < bx ? ax : bx, hi_x = ax < bx ? bx : ax;
    double lo_y = ay < by ? ay : by, hi_y = ay < by ? by : ay;
    if (!(lo_x <= z[2] + margin && hi_x >= z[0] - margin && lo_y <= z[3] + margin
          && hi_y >= z[1] - margin))
        return 0.0;
    double length = hypot(dx, dy);
    double cx = z[4] - ax, cy = z[5] - ay;
    if (!(fabs(cx * dy - cy * dx) <= (z[6] + margin) * (length > 1e-300 ? length : 1e-300)))
        return 0.0;
    const double *e = z + 8;
    double t_in, t_out;
    if (z[7] != 0.0) {  /* disc of radius r + margin */
        double r = e[2] + margin, fx = ax - e[0], fy = ay - e[1];
        double a = dx * dx + dy * dy;
        if (a < 1e-300) a = 1e-300;
        double b = fx * dx + fy * dy;
        double disc = b * b - a * (fx * fx + fy * fy - r * r);
        double root = sqrt(disc > 0.0 ? disc : 0.0);
        if (disc > 0) {
            t_in = (-b - root) / a;
            if (t_in < 0.0) t_in = 0.0;
            t_out = (-b + root) / a;
            if (t_out > 1.0) t_out = 1.0;
        } else {
            t_in = 1.0;
            t_out = 0.0;
        }
    } else {  /* Cyrus-Beck against the edges pushed out by margin */
        double lo = 0.0, hi = 1.0;
        int outside = 0;
        for (Py_ssize_t k = 0; k < K; k++) {
            double nx = e[3 * k], ny = e[3 * k + 1], off = e[3 * k + 2];
            if (isinf(off)) continue;
            double num = off + margin - (nx * ax + ny * ay), den = nx * dx + ny * dy;
            if (den < 0) {
                double t = num / den;
                if (t > lo) lo = t;
            } else if (den > 0) {
                double t = num / den;
                if (t < hi) hi = t;
            } else if (num < 0) {
                outside = 1;
            }
        }
        t_in = lo;
        t_out = outside ? lo : hi;
    }
    double inside = t_out - t_in;
    return inside > 0.0 ? inside * length : 0.0;
}

/* The two entry points below share this: (pop, a, b, discs, samples, params, out), where a, b
 * are the node x and y (pop, n+1), or, with `lateral`, the offsets (pop, n-1) and the frame of
 * the lateral encoding (track.LateralEncoding), decoded here with the arithmetic of its
 * decode_xy (node i = offset_i * normal + base_i; S and T fixed), so both give the same numbers.
 *   frame  float64 (6 + 2(n-1),): S x y, T x y, normal x y, then base_i x y
 */
static PyObject *cost_violation(PyObject *args, int lateral)
{
    PyObject *oa, *ob, *od, *os_, *op, *oo;
    Py_ssize_t pop;
    if (!PyArg_ParseTuple(args, "nOOOOOO", &pop, &oa, &ob, &od, &os_, &op, &oo))
        return NULL;
    Py_buffer bufs[6];
    int got = 0;
    PyObject *result = NULL;
    double *scratch = NULL, *dirs = NULL;
    Py_ssize_t *next_valid = NULL;
#define TAKE(call) do { if ((call) < 0) goto done; got++; } while (0)
    TAKE(get_buffer(op, &bufs[got], 0, "params", P_COUNT));
    const double *p = bufs[0].buf;
    Py_ssize_t nodes = (Py_ssize_t)p[P_NODES];
    if (pop < 0 || nodes < 2) {
        PyErr_SetString(PyExc_ValueError, "need pop >= 0 and at least 2 nodes per track");
        goto done;
    }
    Py_ssize_t inner = nodes - 2;
    if (lateral) {
        TAKE(get_buffer(oa, &bufs[got], 0, "offsets", pop * inner));
        TAKE(get_buffer(ob, &bufs[got], 0, "frame", 6 + 2 * inner));
    } else {
        TAKE(get_buffer(oa, &bufs[got], 0, "x", pop * nodes));
        TAKE(get_buffer(ob, &bufs[got], 0, "y", pop * nodes));
    }
    TAKE(get_buffer(od, &bufs[got], 0, "discs", -1));
    TAKE(get_buffer(os_, &bufs[got], 0, "samples", -1));
    TAKE(get_buffer(oo, &bufs[got], 1, "out", pop * 2));
#undef TAKE
    if (bufs[3].len % (4 * sizeof(double)) != 0) {
        PyErr_SetString(PyExc_ValueError, "discs: expected rows of 4 float64 values");
        goto done;
    }
    scratch = PyMem_RawMalloc(2 * nodes * sizeof(double));
    dirs = PyMem_RawMalloc(2 * nodes * sizeof(double));
    next_valid = PyMem_RawMalloc(nodes * sizeof(Py_ssize_t));
    if (scratch == NULL || dirs == NULL || next_valid == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    {
        const double *a = bufs[1].buf, *b = bufs[2].buf, *discs = bufs[3].buf;
        const double *samples = bufs[4].buf;
        double *out = bufs[5].buf, *xs = scratch, *ys = scratch + nodes;
        Py_ssize_t m = bufs[3].len / (4 * (Py_ssize_t)sizeof(double));
        Py_ssize_t s = bufs[4].len / (Py_ssize_t)sizeof(double);
        double cos_max = cos(p[P_MAX_TURN]);
        Py_BEGIN_ALLOW_THREADS
        if (lateral) {
            xs[0] = b[0];
            ys[0] = b[1];
            xs[nodes - 1] = b[2];
            ys[nodes - 1] = b[3];
        }
        for (Py_ssize_t k = 0; k < pop; k++) {
            const double *tx = a + k * nodes, *ty = b + k * nodes;
            if (lateral) {
                const double *o = a + k * inner;
                for (Py_ssize_t i = 0; i < inner; i++) {
                    double t = o[i] * b[4];
                    xs[i + 1] = t + b[6 + 2 * i];
                    t = o[i] * b[5];
                    ys[i + 1] = t + b[7 + 2 * i];
                }
                tx = xs;
                ty = ys;
            }
            one_track(tx, ty, nodes, discs, m, samples, s, p, cos_max, dirs, next_valid,
                      out + 2 * k);
        }
        Py_END_ALLOW_THREADS
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyMem_RawFree(scratch);
    PyMem_RawFree(dirs);
    PyMem_RawFree(next_valid);
    while (got > 0) PyBuffer_Release(&bufs[--got]);
    return result;
}

static PyObject *threat_cost_violation(PyObject *self, PyObject *args)
{
    (void)self;
    return cost_violation(args, 0);
}

/* lateral_cost_violation(pop, offsets, frame, discs, samples, params, out): as
 * threat_cost_violation for tracks given as lateral offsets (see cost_violation). */
static PyObject *lateral_cost_violation(PyObject *self, PyObject *args)
{
    (void)self;
    return cost_violation(args, 1);
}

static int get_index_buffer(PyObject *obj, Py_buffer *view, const char *name)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    if (view->itemsize != 8 || view->format == NULL
        || (strcmp(view->format, "q") != 0 && strcmp(view->format, "l") != 0)) {
        PyErr_Format(PyExc_ValueError, "%s: expected contiguous int64 values", name);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static Py_ssize_t cell_of(double v, double origin, double width, Py_ssize_t count)
{
    double c = floor((v - origin) / width);
    if (!(c >= 0.0)) return 0;  /* NaN too */
    if (c >= (double)count) return count - 1;
    return (Py_ssize_t)c;
}

static PyObject *zone_length_inside(PyObject *self, PyObject *args)
{
    PyObject *ox, *oy, *oz, *og, *ocs, *oci, *oo;
    Py_ssize_t pop, nodes, K;
    double margin;
    (void)self;
    if (!PyArg_ParseTuple(args, "nnOOOndOOOO", &pop, &nodes, &ox, &oy, &oz, &K, &margin, &og,
                          &ocs, &oci, &oo))
        return NULL;
    if (pop < 0 || nodes < 2 || K < 1) {
        PyErr_SetString(PyExc_ValueError, "need pop >= 0, at least 2 nodes and K >= 1");
        return NULL;
    }
    Py_buffer bufs[7];
    int got = 0;
    PyObject *result = NULL;
    int *stamp = NULL;
#define TAKE(call) do { if ((call) < 0) goto done; got++; } while (0)
    TAKE(get_buffer(ox, &bufs[got], 0, "x", pop * nodes));
    TAKE(get_buffer(oy, &bufs[got], 0, "y", pop * nodes));
    TAKE(get_buffer(oz, &bufs[got], 0, "zones", -1));
    TAKE(get_buffer(og, &bufs[got], 0, "grid", 6));
    TAKE(get_index_buffer(ocs, &bufs[got], "cell_start"));
    TAKE(get_index_buffer(oci, &bufs[got], "cell_items"));
    TAKE(get_buffer(oo, &bufs[got], 1, "out", pop));
#undef TAKE
    Py_ssize_t row = 8 + 3 * K;
    if (bufs[2].len % (row * (Py_ssize_t)sizeof(double)) != 0) {
        PyErr_Format(PyExc_ValueError, "zones: expected rows of %zd float64 values", row);
        goto done;
    }
    const double *g = bufs[3].buf;
    Py_ssize_t cols = (Py_ssize_t)g[4], rows = (Py_ssize_t)g[5];
    Py_ssize_t P = bufs[2].len / (row * (Py_ssize_t)sizeof(double));
    Py_ssize_t n_items = bufs[5].len / 8;
    const long long *start = bufs[4].buf, *items = bufs[5].buf;
    if (cols < 1 || rows < 1 || !(g[2] > 0) || !(g[3] > 0)
        || bufs[4].len != (cols * rows + 1) * 8 || start[0] != 0
        || start[cols * rows] != n_items) {
        PyErr_SetString(PyExc_ValueError, "grid: inconsistent cells");
        goto done;
    }
    for (Py_ssize_t c = 0; c < cols * rows; c++)
        if (start[c + 1] < start[c]) {
            PyErr_SetString(PyExc_ValueError, "grid: cell_start must not decrease");
            goto done;
        }
    for (Py_ssize_t k = 0; k < n_items; k++)
        if (items[k] < 0 || items[k] >= P) {
            PyErr_SetString(PyExc_ValueError, "grid: a cell lists a piece that does not exist");
            goto done;
        }
    stamp = PyMem_RawMalloc((P > 0 ? P : 1) * sizeof(int));
    if (stamp == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t p = 0; p < P; p++) stamp[p] = -1;
    {
        const double *x = bufs[0].buf, *y = bufs[1].buf, *zones = bufs[2].buf;
        double *out = bufs[6].buf;
        int seg_id = 0;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < pop; k++) {
            const double *tx = x + k * nodes, *ty = y + k * nodes;
            double total = 0.0;
            for (Py_ssize_t i = 0; i + 1 < nodes; i++, seg_id++) {
                double ax = tx[i], ay = ty[i], dx = tx[i + 1] - ax, dy = ty[i + 1] - ay;
                double lo_x = dx < 0 ? ax + dx : ax, hi_x = dx < 0 ? ax : ax + dx;
                double lo_y = dy < 0 ? ay + dy : ay, hi_y = dy < 0 ? ay : ay + dy;
                Py_ssize_t c0 = cell_of(lo_x, g[0], g[2], cols), c1 = cell_of(hi_x, g[0], g[2], cols);
                Py_ssize_t r0 = cell_of(lo_y, g[1], g[3], rows), r1 = cell_of(hi_y, g[1], g[3], rows);
                if (seg_id == 0x7fffffff) {  /* stamps wrap: clear them */
                    for (Py_ssize_t p = 0; p < P; p++) stamp[p] = -1;
                    seg_id = 0;
                }
                for (Py_ssize_t r = r0; r <= r1; r++)
                    for (Py_ssize_t c = c0; c <= c1; c++) {
                        Py_ssize_t cell = r * cols + c;
                        for (long long q = start[cell]; q < start[cell + 1]; q++) {
                            Py_ssize_t p = (Py_ssize_t)items[q];
                            if (stamp[p] == seg_id) continue;  /* met in an earlier cell */
                            stamp[p] = seg_id;
                            total += piece_length(zones + p * row, K, margin, ax, ay, dx, dy);
                        }
                    }
            }
            out[k] = total;
        }
        Py_END_ALLOW_THREADS
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyMem_RawFree(stamp);
    while (got > 0) PyBuffer_Release(&bufs[--got]);
    return result;
}

/* Terrain (issue 18): the searches' altitude terms, as altitude.search_terms and
 * terrain.surface.Terrain.height compute them (same operations in the same order; sums
 * in loop order, where numpy sums pairwise: equal to rounding).
 *   heights  float64 (ny, nx), row i at y0 + i dy, column j at x0 + j dx (m AMSL)
 *   grid     float64 (4,): x0, y0, dx, dy (km)
 */
static Py_ssize_t grid_index(double f, Py_ssize_t last)
{
    if (!(f >= 0.0)) return 0;  /* NaN too, as numpy's clamped integer cast */
    if (f > (double)last) return last;
    return (Py_ssize_t)f;
}

static double bilinear(const double *h, Py_ssize_t nx, Py_ssize_t ny, const double *g,
                       double px, double py)
{
    double u = (px - g[0]) / g[2], v = (py - g[1]) / g[3];
    Py_ssize_t j = grid_index(floor(u), nx - 2), i = grid_index(floor(v), ny - 2);
    double fu = u - (double)j, fv = v - (double)i;
    const double *r = h + i * nx + j;
    return r[0] * (1 - fu) * (1 - fv) + r[1] * fu * (1 - fv) + r[nx] * (1 - fu) * fv
        + r[nx + 1] * fu * fv;
}

/* terrain_heights(count, xy, heights, nx, ny, grid, out): the height at each of count
 * points xy (count, 2) km into out (count,). */
static PyObject *terrain_heights(PyObject *self, PyObject *args)
{
    PyObject *oxy, *oh, *og, *oo, *result = NULL;
    Py_ssize_t count, nx, ny, k;
    Py_buffer bufs[4];
    int got = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "nOOnnOO", &count, &oxy, &oh, &nx, &ny, &og, &oo)) return NULL;
    if (nx < 2 || ny < 2) {
        PyErr_SetString(PyExc_ValueError, "terrain_heights: the grid needs 2 x 2 heights");
        return NULL;
    }
    if (get_buffer(oxy, &bufs[got], 0, "xy", 2 * count) < 0) goto done;
    got++;
    if (get_buffer(oh, &bufs[got], 0, "heights", nx * ny) < 0) goto done;
    got++;
    if (get_buffer(og, &bufs[got], 0, "grid", 4) < 0) goto done;
    got++;
    if (get_buffer(oo, &bufs[got], 1, "out", count) < 0) goto done;
    got++;
    {
        const double *xy = bufs[0].buf, *h = bufs[1].buf, *g = bufs[2].buf;
        double *out = bufs[3].buf;
        for (k = 0; k < count; k++) out[k] = bilinear(h, nx, ny, g, xy[2 * k], xy[2 * k + 1]);
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    while (got > 0) PyBuffer_Release(&bufs[--got]);
    return result;
}

/* altitude_terms(pop, nodes, tracks, heights, nx, ny, grid, params, out): per track of
 * `nodes` nodes (pop, nodes, 3: x, y km, z m AMSL), the 3-D additions to J and the altitude
 * violation of altitude.search_terms into out (pop, 2).
 *   params  float64 (7,): min_agl, max_agl (m), tan of the climb and descent limits,
 *           w_length, w_agl, samples per segment
 */
static PyObject *altitude_terms(PyObject *self, PyObject *args)
{
    PyObject *on, *oh, *og, *op, *oo, *result = NULL;
    Py_ssize_t pop, nodes, nx, ny, t, k, s, m;
    Py_buffer bufs[5];
    int got = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "nnOOnnOOO", &pop, &nodes, &on, &oh, &nx, &ny, &og, &op, &oo))
        return NULL;
    if (nx < 2 || ny < 2 || nodes < 2) {
        PyErr_SetString(PyExc_ValueError, "altitude_terms: 2 x 2 heights and 2 nodes at least");
        return NULL;
    }
    if (get_buffer(on, &bufs[got], 0, "nodes", 3 * pop * nodes) < 0) goto done;
    got++;
    if (get_buffer(oh, &bufs[got], 0, "heights", nx * ny) < 0) goto done;
    got++;
    if (get_buffer(og, &bufs[got], 0, "grid", 4) < 0) goto done;
    got++;
    if (get_buffer(op, &bufs[got], 0, "params", 7) < 0) goto done;
    got++;
    if (get_buffer(oo, &bufs[got], 1, "out", 2 * pop) < 0) goto done;
    got++;
    {
        const double *all = bufs[0].buf, *h = bufs[1].buf, *g = bufs[2].buf, *p = bufs[3].buf;
        double *out = bufs[4].buf;
        double lo = p[0], hi = p[1], rise = p[2], fall = p[3], w_length = p[4], w_agl = p[5];
        double band = hi - lo;
        m = (Py_ssize_t)p[6];
        for (t = 0; t < pop; t++) {
            const double *q = all + 3 * nodes * t;
            double climb = 0.0, under = 0.0, over = 0.0, steep = 0.0, agl_cost = 0.0;
            for (k = 0; k + 1 < nodes; k++) {
                const double *a = q + 3 * k, *b = a + 3;
                double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
                double lh = hypot(dx, dy) * 1000.0, sum_agl = 0.0;
                double dzk = dz / 1000.0;
                climb += dzk * dzk;
                for (s = 0; s < m; s++) {
                    double f = ((double)s + 0.5) / (double)m;
                    double agl = (a[2] + f * dz) - bilinear(h, nx, ny, g, a[0] + f * dx,
                                                            a[1] + f * dy);
                    double below = lo - agl, above = agl - hi;
                    /* np.maximum(e, 0): a NaN (a void) stays NaN */
                    if (below > 0.0 || below != below) under += below;
                    if (above > 0.0 || above != above) over += above;
                    sum_agl += agl;
                }
                if (dz - rise * lh > 0.0) steep += dz - rise * lh;
                if (-dz - fall * lh > 0.0) steep += -dz - fall * lh;
                if (w_agl != 0.0)
                    agl_cost += sqrt(lh * lh + dz * dz) / 1000.0 * (sum_agl / (double)m);
            }
            out[2 * t] = w_length * climb + (w_agl != 0.0 ? w_agl * agl_cost / 1000.0 : 0.0);
            out[2 * t + 1] = (under + over) / (band * (double)m) + steep / band;
        }
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    while (got > 0) PyBuffer_Release(&bufs[--got]);
    return result;
}

static PyMethodDef methods[] = {
    {"threat_cost_violation", threat_cost_violation, METH_VARARGS,
     "J and V (zones excluded) of a population of tracks; see _fastcost.c."},
    {"lateral_cost_violation", lateral_cost_violation, METH_VARARGS,
     "threat_cost_violation for tracks in the lateral encoding; see _fastcost.c."},
    {"zone_length_inside", zone_length_inside, METH_VARARGS,
     "Length of each track inside the grown zone pieces; see _fastcost.c."},
    {"terrain_heights", terrain_heights, METH_VARARGS,
     "Bilinear terrain heights at points; see _fastcost.c."},
    {"altitude_terms", altitude_terms, METH_VARARGS,
     "The searches' 3-D cost additions and altitude violation; see _fastcost.c."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastcost", NULL, -1, methods};

PyMODINIT_FUNC PyInit__fastcost(void) { return PyModule_Create(&module); }
