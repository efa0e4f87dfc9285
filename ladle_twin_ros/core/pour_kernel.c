/* Eq. 12 integrated along a whole tilt grid: the offline pour's inner loop (core/pour_kernel.py
 * loads it with ctypes and documents it). The steps are core.flow.pour_step's, line for line;
 * test/core/test_pour_kernel.py holds the two equal. Built with -ffp-contract=off: no fused
 * multiply-add, so each operation rounds as Python's does.
 *
 * It is also a (method-less) CPython extension module, so the package's build and install
 * (setuptools, colcon) place it like any other and Python finds it by its module name. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

typedef struct {
    const double *row_volumes, *row_depths; /* n_rows x row_len, C order */
    const uint8_t *row_known;
    int64_t n_rows, row_len;
    const double *empty_volumes, *empty_depths;
    int64_t empty_len;
    double theta_min, theta_step, empty_angle;
    double no_surface; /* core.flow.NO_SURFACE: an area at most this is none */
} Rows;

/* Eq. 11 (with Eq. 14-15's lip): the flow over the lip at ``head``, m^3/s */
static double flow_rate(double head, double c, double lip_radius, double sqrt_2g) {
    double h = head < lip_radius ? head : lip_radius;
    return (4.0 / 3.0) * c * sqrt(h * (2.0 * lip_radius - h)) * sqrt_2g * head * sqrt(head);
}

/* the depth at ``volume`` in a row (volumes rising), linear between its points (bisect_right) */
static double depth_of(const double *volumes, const double *depths, int64_t n, double volume) {
    int64_t lo = 0, hi = n;
    while (lo < hi) {
        int64_t mid = (lo + hi) / 2;
        if (volume < volumes[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    if (lo <= 0)
        return depths[0];
    if (lo >= n)
        return depths[n - 1];
    double v0 = volumes[lo - 1], v1 = volumes[lo];
    return depths[lo - 1] + (depths[lo] - depths[lo - 1]) * (volume - v0) / (v1 - v0);
}

/* core.flow.head: the head over the lip; *need = the row of depths it needs first, else -1 */
static double head(double volume, double capacity, double area, double free_head, double theta,
                   const Rows *r, int64_t *need) {
    *need = -1;
    double v_r = volume - capacity;
    if (v_r <= 0.0)
        return 0.0;
    double slab = area > r->no_surface ? v_r / area : INFINITY;
    if (slab <= free_head)
        return slab;
    double pos = (theta - r->theta_min) / r->theta_step;
    int64_t i = (int64_t)pos;
    if (i < 0)
        i = 0;
    if (i > r->n_rows - 2)
        i = r->n_rows - 2;
    if (!r->row_known[i]) {
        *need = i;
        return 0.0;
    }
    if (!r->row_known[i + 1]) {
        *need = i + 1;
        return 0.0;
    }
    double below = depth_of(r->row_volumes + i * r->row_len, r->row_depths + i * r->row_len, r->row_len, volume);
    double above = depth_of(r->row_volumes + (i + 1) * r->row_len, r->row_depths + (i + 1) * r->row_len,
                            r->row_len, volume);
    double bound = below + (pos - (double)i) * (above - below);
    if (theta < r->empty_angle) {
        double at_empty = depth_of(r->empty_volumes, r->empty_depths, r->empty_len, volume);
        bound = at_empty < bound ? at_empty : bound;
    }
    return slab < bound ? slab : bound;
}

/* volume[k + 1] from volume[k] for k from ``first`` on; ``at`` / ``mid``: (capacity, area, free
 * head, tilt) rows at the grid's points (n + 1) and the steps' middles (n). Returns n when done
 * (*need = -1), or the step k that needs row *need of depths first. */
int64_t integrate_volume(double *volume, int64_t first, int64_t n, const double *steps, const double *at,
                         const double *mid, const double *c_at, double lip_radius, double sqrt_2g,
                         const double *row_volumes, const double *row_depths, const uint8_t *row_known,
                         int64_t n_rows, int64_t row_len, const double *empty_volumes,
                         const double *empty_depths, int64_t empty_len, double theta_min, double theta_step,
                         double empty_angle, double no_surface, int64_t *need) {
    Rows r = {row_volumes, row_depths, row_known, n_rows, row_len, empty_volumes, empty_depths, empty_len,
              theta_min, theta_step, empty_angle, no_surface};
    *need = -1;
    for (int64_t k = first; k < n; k++) {
        const double *a = at + 4 * k, *a1 = at + 4 * (k + 1), *m = mid + 4 * k;
        double v = volume[k], dt = steps[k], c = c_at[k];
        double above_end = v - a1[0];
        double poured = 0.0;
        if (above_end > 0.0) {
            double half = 0.0;
            int outrun = 0;
            if (v > a[0]) {
                double h = head(v, a[0], a[1], a[2], a[3], &r, need);
                if (*need >= 0)
                    return k;
                half = flow_rate(h, c, lip_radius, sqrt_2g) * 0.5 * dt;
                if (!(half < v - a[0])) { /* a stream that outruns the step: all above goes */
                    poured = above_end;
                    outrun = 1;
                }
            }
            if (!outrun && v - half > m[0]) {
                double h = head(v - half, m[0], m[1], m[2], m[3], &r, need);
                if (*need >= 0)
                    return k;
                poured = flow_rate(h, c, lip_radius, sqrt_2g) * dt;
                poured = poured < above_end ? poured : above_end;
            }
        }
        volume[k + 1] = v - poured;
    }
    return n;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pour_kernel",
                                    "Eq. 12 along a tilt grid, compiled (see core/pour_kernel.py).", -1, NULL};

PyMODINIT_FUNC PyInit__pour_kernel(void) { return PyModule_Create(&module); }
