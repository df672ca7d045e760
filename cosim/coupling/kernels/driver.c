/* The compiled coupled-step driver (cosim/coupling/driver.py): a block of implicit steps of a
 * force-driven FMI 2 vehicle on a modal bridge (alone, or with its full-order track: see
 * track_side), interface Newton, in one call.
 *
 * Per step it does what the Python reference path does (cosim/coupling/schemes.py
 * ImplicitScheme with ports.ForcePort, flexibility.InterfaceFlexibility, accel.newton and two
 * convergence.AbsRelMeasure), in the same order and with the same definitions:
 *   guess (linear or constant predictor, F >= 0), wheels on the bridge, mode shapes there
 *   (the modal stepper's kernel), the rail flexibility G_rail, fmi2GetFMUstate + a copy of
 *   the modal state; then repeat: fmi2SetReal forces, fmi2DoStep, fmi2GetReal wheel z / vz,
 *   the modal load and HHT update, rail displacement under the wheels, penetration, contact
 *   law, the force and penetration measures, the Newton update with the structured solve
 *   (the bridge-coupled groups as one dense LU, every other group on its own), F >= 0,
 *   restore both sides. After convergence the step's outputs go into the block arrays.
 *
 * The FMU is called through the function pointers of its loaded binary and the bridge through
 * the modal stepper's own kernels (bridge_solver/kernels/contacts.c), so any FMI 2
 * co-simulation FMU the force port accepts runs here with the same numbers as in Python.
 *
 * Returns the number of steps completed; d->err says why it stopped early (DRV_* codes), with
 * the step row, wheel or output index and value so that Python raises the same errors as the
 * reference path.
 *
 * Compiled with -ffp-contract=off like the bridge kernels (no fused multiply-adds).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*set_real_t)(void *, const unsigned *, size_t, const double *);
typedef int (*get_real_t)(void *, const unsigned *, size_t, double *);
typedef int (*do_step_t)(void *, double, double, int);
typedef int (*get_state_t)(void *, void **);
typedef int (*set_state_t)(void *, void *);
typedef int (*mode_shapes_t)(const void *, ptrdiff_t, const double *, const double *, double *,
                             ptrdiff_t *);
typedef void (*hht_step_t)(ptrdiff_t, const double *, const double *, double *);
/* BLAS / LAPACK through scipy's cython_blas / cython_lapack (Fortran conventions) */
typedef void (*dsyrk_t)(const char *, const char *, const int *, const int *, const double *,
                        const double *, const int *, const double *, double *, const int *);
typedef void (*dgesv_t)(const int *, const int *, double *, const int *, int *, double *,
                        const int *, int *);
/* the tracked bridge's kernels (bridge_solver/kernels/track.c) */
typedef void (*track_step_t)(const void *, const double *, const double *, const double *,
                             const double *, const double *, const double *, double *, double *,
                             double *, double *);
typedef void (*track_correct_t)(const void *, const double *, ptrdiff_t, const ptrdiff_t *,
                                const ptrdiff_t *, const double *, double *, double *, double *,
                                double *);
typedef void (*track_flex_t)(ptrdiff_t, ptrdiff_t, const double *, double, const ptrdiff_t *,
                             const double *, const unsigned char *, double *, double *);

/* A modal bridge with its full-order track (bridge_solver/tracked.py, TrackedStepper with
 * ModalTrackHHT and its kernel), stepped as the Python stepper steps it: the first evaluation
 * of a coupled step is a full step (cosim_track_step) from the state at t_n; a repeat with
 * other forces is lazy, the rail under the contacts being the full step's plus G df; after
 * convergence the state is the full step's corrected for df (cosim_track_correct) when the
 * last evaluation was a repeat. The contacts are located as RailInterpolator.locate_checked
 * does (search keys, Hermite coefficient rows) and their flexibility is gathered as
 * ModalTrackHHT.contact_flexibility does (blocks of T kept while a contact's rows stay). */
typedef struct {
    const void *table;        /* track_step_table of track.c */
    track_step_t step;
    track_correct_t correct;
    track_flex_t flexibility;
    ptrdiff_t n_dof, nb, n_bed; /* coupled coordinates, bridge coordinates (modes), bed springs */
    double alpha;
    /* the rail search (RailInterpolator.search_table, local_power_coefficients) */
    const double *keys;
    ptrdiff_t n_keys;
    const double *x0_rows;    /* (n_keys + 1,) */
    double x_lo, x_hi;
    const double *coef;       /* (n_keys + 1, 4, 4) powers x slots */
    const ptrdiff_t *elem_dofs; /* (n_keys + 1, 4) by first node (node -1: the last row) */
    const ptrdiff_t *row_of;  /* (n_dof,) row of a rail DOF in T and Y */
    const double *T;          /* (n_rail, n_rail) */
    ptrdiff_t n_rail;
    double flex_scale;
    const double *Y;          /* (n_rail, nb + n_bed) */
    /* the state at t_n (in/out; the caller reads the arrays these point to after a call) */
    double *u, *v, *a, *bed, *load;
    /* the full step of the current coupled step */
    double *fu, *fv, *fa, *fbed, *fload;
    double *full_force;       /* (n,) its contact forces (on the track: -F) */
    double *w_full;           /* (n,) its rail displacement under the contacts */
    double *change;           /* (n,) the last evaluation's forces minus the full step's */
    int pending;              /* the last evaluation was a repeat: the state needs correcting */
    /* the contacts of the step (scratch) */
    double *weights;          /* (n, 4) */
    ptrdiff_t *dofs, *rows;   /* (n, 4) */
    ptrdiff_t *prev_rows;     /* (n, 4) the rows of the last flexibility */
    ptrdiff_t prev_na;        /* -1: none yet */
    unsigned char *changed;   /* (n,) */
    double *blocks;           /* (n, n, 16) */
    ptrdiff_t *c_rows, *c_tdof; /* (4 n,) the correction's terms */
    double *c_vals;
} track_side;

enum {
    DRV_OK = 0,
    DRV_NOT_CONVERGED = 1,
    DRV_NON_FINITE = 2,   /* penetration not finite: index = wheel */
    DRV_FMU_STATUS = 3,   /* an FMI call returned error/fatal: index = which call */
    DRV_FMU_OUTPUT = 4,   /* an FMU output not finite: index = output, value = raw value */
    DRV_CAR_OUTPUT = 5,   /* a car output not finite: index, value */
    DRV_SINGULAR = 6,     /* Newton matrix singular */
    DRV_BRIDGE = 7        /* the bridge kernel refused the positions */
};
enum { CALL_SET_REAL = 0, CALL_DO_STEP = 1, CALL_GET_REAL = 2, CALL_GET_STATE = 3,
       CALL_SET_STATE = 4, CALL_GET_CARS = 5 };
enum { LAW_LINEAR = 0, LAW_HERTZ = 1 };

typedef struct {
    /* ---- vehicle FMU */
    void *component;
    set_real_t set_real;
    get_real_t get_real;
    do_step_t do_step;
    get_state_t get_state;
    set_state_t set_state;
    void *fmu_state;          /* in/out: the snapshot slot (fmi2FMUstate) */
    const unsigned *in_vr;    /* (n,) force inputs */
    double *in_buf;           /* (n,) */
    const double *in_scale;   /* (n,) SI value = FMU value * scale */
    const unsigned *out_vr;   /* (n_out,) outputs: z at z_off.., vz at v_off.. */
    ptrdiff_t n_out;
    double *out_buf;          /* (n_out,) raw, as read */
    const double *out_scale;  /* (n_out,) */
    ptrdiff_t z_off, v_off;
    const unsigned *car_vr;   /* (n_car,) car outputs, read once per converged step */
    ptrdiff_t n_car;
    double *car_buf;
    const double *car_scale;
    int check_outputs;
    double clock_base, clock_step; /* in/out: the slave's clock (base + n step) */
    long long clock_n;
    /* ---- wheels and contact */
    ptrdiff_t n;
    const double *delta0;     /* (n,) static compression */
    const double *offsets;    /* (n,) search-key offsets of the wheels' rail lines */
    double lo, hi;            /* the stretch of track the bridge solver models */
    int law;
    const double *stiffness;  /* (n,) linear laws */
    double hertz_g;           /* Hertz constant G */
    /* ---- coupling */
    int max_iterations;
    double f_abs, f_rel, d_abs, d_rel;
    int linear;               /* linear force predictor */
    double *forces, *previous; /* in/out (n,) the last two steps' forces */
    long long step;           /* in/out: 0-based index of the next step */
    double dt;
    /* ---- the vehicle's step compliance S, block-diagonal over groups (CSR member lists) */
    const double *S;          /* (n, n) */
    const ptrdiff_t *group_of; /* (n,) */
    ptrdiff_t n_groups;
    const ptrdiff_t *group_start; /* (n_groups + 1,) */
    const ptrdiff_t *group_members; /* (n,) */
    /* ---- modal bridge */
    const void *table;        /* contact_table of contacts.c */
    ptrdiff_t m;
    const double *transition; /* (3, 5, m) */
    const double *flex;       /* (m,) (1 + alpha) beta dt^2 / s_i */
    double *z;                /* in/out (5, m): q, q', q'', load(t_n), scratch */
    double bridge_time;       /* in/out */
    mode_shapes_t mode_shapes;
    hht_step_t hht_step;
    const double *phi_obs;    /* (p, m) */
    ptrdiff_t n_obs;
    const double *sqrt_flex;  /* (m,) */
    dsyrk_t dsyrk;            /* NULL: the loops below */
    dgesv_t dgesv;
    /* ---- scratch (allocated by the caller) */
    double *psi;              /* (n, m) */
    ptrdiff_t *same;          /* (n,) */
    double *xa, *offa, *fa, *wa; /* (n,) */
    ptrdiff_t *active, *coupled; /* (n,) */
    unsigned char *group_coupled; /* (n_groups,) */
    double *g_rail;           /* (n, n) */
    double *gc;               /* (n, n) the coupled block S + G_rail */
    double *amat;             /* (n, n) */
    ptrdiff_t *piv;           /* (n,) */
    double *zsave;            /* (4, m) */
    double *znew;             /* (3, m) */
    double *work;             /* (8 n) */
    double *phi_d;            /* (n, m) scaled mode shapes of the distinct contacts */
    double *g_d;              /* (n, n) their flexibility (column-major, upper) */
    ptrdiff_t *rep;           /* (n,) contact -> distinct index, -1 off the rails */
    ptrdiff_t *rep_row;       /* (n,) distinct index -> its contact */
    double *f_d;              /* (n,) forces summed per distinct contact */
    int *ipiv;                /* (n,) */
    double *lu_store;         /* the free groups' kept factors, group g at lu_offset[g] */
    const ptrdiff_t *lu_offset; /* (n_groups,) */
    ptrdiff_t *lu_piv;        /* (n,) group g's pivots at group_start[g] */
    double *lu_tangent;       /* (n,) the tangents they were made with */
    unsigned char *lu_valid;  /* (n_groups,) all 0 at the start */
    ptrdiff_t n_distinct;
    track_side *track;        /* NULL: the modal bridge above; else the tracked one */
    /* ---- error report */
    int err;
    int err_call, err_status;
    ptrdiff_t err_index;
    double err_value, err_norm;
} driver;

typedef struct {
    const double *x, *r;      /* (rows, n) wheel positions, irregularity */
    double *forces, *penetration, *z, *vz, *w_rail; /* (rows, n) */
    int *iterations;          /* (rows,) */
    double *residual;         /* (rows,) */
    double *obs;              /* (rows, 3, p) */
    double *cars;             /* (rows, n_car) in SI */
} block;

static double clamp_low(double v) { return v < 0.0 ? 0.0 : v; } /* np.maximum(v, 0): NaN stays */

static double clock_time(const driver *d)
{
    return d->clock_n ? d->clock_base + (double)d->clock_n * d->clock_step : d->clock_base;
}

static int fail_call(driver *d, int call, int status)
{
    d->err = DRV_FMU_STATUS;
    d->err_call = call;
    d->err_status = status;
    return -1;
}

/* A (k, k) row-major: LU with partial pivoting in place (as LAPACK dgetrf); 1 if singular. */
static int lu_factor(double *a, ptrdiff_t k, ptrdiff_t *piv)
{
    for (ptrdiff_t j = 0; j < k; ++j) {
        ptrdiff_t p = j;
        double best = fabs(a[j * k + j]);
        for (ptrdiff_t i = j + 1; i < k; ++i) {
            const double v = fabs(a[i * k + j]);
            if (v > best) {
                best = v;
                p = i;
            }
        }
        piv[j] = p;
        if (a[p * k + j] == 0.0) return 1;
        if (p != j)
            for (ptrdiff_t c = 0; c < k; ++c) {
                const double t = a[j * k + c];
                a[j * k + c] = a[p * k + c];
                a[p * k + c] = t;
            }
        const double inv = 1.0 / a[j * k + j];
        for (ptrdiff_t i = j + 1; i < k; ++i) {
            const double l = a[i * k + j] * inv;
            a[i * k + j] = l;
            if (l == 0.0) continue;
            double *restrict ri = a + i * k;
            const double *restrict rj = a + j * k;
            for (ptrdiff_t c = j + 1; c < k; ++c) ri[c] -= l * rj[c];
        }
    }
    return 0;
}

/* b = A^-1 b with the factors of lu_factor (as LAPACK dgetrs). */
static void lu_apply(const double *a, ptrdiff_t k, const ptrdiff_t *piv, double *b)
{
    for (ptrdiff_t j = 0; j < k; ++j) {
        const ptrdiff_t p = piv[j];
        if (p != j) {
            const double t = b[j];
            b[j] = b[p];
            b[p] = t;
        }
    }
    for (ptrdiff_t i = 1; i < k; ++i) {
        double s = b[i];
        for (ptrdiff_t c = 0; c < i; ++c) s -= a[i * k + c] * b[c];
        b[i] = s;
    }
    for (ptrdiff_t i = k - 1; i >= 0; --i) {
        double s = b[i];
        for (ptrdiff_t c = i + 1; c < k; ++c) s -= a[i * k + c] * b[c];
        b[i] = s / a[i * k + i];
    }
}

static int lu_solve(double *a, ptrdiff_t k, double *b, ptrdiff_t *piv)
{
    if (lu_factor(a, k, piv)) return 1;
    lu_apply(a, k, piv, b);
    return 0;
}

/* Contact force and tangent of the law at penetration delta. */
static void contact_law(const driver *d, ptrdiff_t i, double delta, double *f, double *t)
{
    if (d->law == LAW_LINEAR) {
        if (delta > 0.0) {
            *f = d->stiffness[i] * delta;
            *t = d->stiffness[i];
        } else {
            *f = 0.0;
            *t = 0.0;
        }
    } else {
        const double dd = delta > 0.0 ? delta : 0.0;
        const double root = sqrt(dd / d->hertz_g);
        *f = root * root * root;
        *t = 1.5 * root / d->hertz_g;
    }
}

/* y = G x with G = S (block-diagonal over groups) + G_rail on the active wheels. */
static void flex_matvec(const driver *d, ptrdiff_t na, const double *x, double *y)
{
    const ptrdiff_t n = d->n;
    for (ptrdiff_t i = 0; i < n; ++i) {
        const ptrdiff_t g = d->group_of[i];
        double s = 0.0;
        for (ptrdiff_t q = d->group_start[g]; q < d->group_start[g + 1]; ++q) {
            const ptrdiff_t j = d->group_members[q];
            s += d->S[i * n + j] * x[j];
        }
        y[i] = s;
    }
    for (ptrdiff_t a = 0; a < na; ++a) {
        double s = 0.0;
        for (ptrdiff_t b = 0; b < na; ++b) s += d->g_rail[a * na + b] * x[d->active[b]];
        y[d->active[a]] += s;
    }
}

/* out = (I + diag(t) G)^-1 rhs: the bridge-coupled groups as one system, the others alone. */
static int newton_solve(driver *d, ptrdiff_t nc, const double *t, const double *rhs, double *out)
{
    const ptrdiff_t n = d->n;
    double *a = d->amat, *b = d->work + 4 * n;
    if (nc && d->dgesv) { /* LAPACK, as the Python path: A column-major */
        for (ptrdiff_t i = 0; i < nc; ++i) {
            const double ti = t[d->coupled[i]];
            for (ptrdiff_t j = 0; j < nc; ++j) a[j * nc + i] = ti * d->gc[i * nc + j];
            a[i * nc + i] += 1.0;
            b[i] = rhs[d->coupled[i]];
        }
        const int ni = (int)nc, one = 1;
        int info = 0;
        d->dgesv(&ni, &one, a, &ni, d->ipiv, b, &ni, &info);
        if (info != 0) return 1;
        for (ptrdiff_t i = 0; i < nc; ++i) out[d->coupled[i]] = b[i];
    } else if (nc) {
        for (ptrdiff_t i = 0; i < nc; ++i) {
            const double ti = t[d->coupled[i]];
            for (ptrdiff_t j = 0; j < nc; ++j) a[i * nc + j] = ti * d->gc[i * nc + j];
            a[i * nc + i] += 1.0;
            b[i] = rhs[d->coupled[i]];
        }
        if (lu_solve(a, nc, b, d->piv)) return 1;
        for (ptrdiff_t i = 0; i < nc; ++i) out[d->coupled[i]] = b[i];
    }
    /* Off the bridge a group's matrix I + diag(t) S_g changes only with its wheels' tangents
     * (constant for a linear law while in contact): its factors are kept until they do. */
    for (ptrdiff_t g = 0; g < d->n_groups; ++g) {
        if (d->group_coupled[g]) {
            d->lu_valid[g] = 0;
            continue;
        }
        const ptrdiff_t g0 = d->group_start[g];
        const ptrdiff_t *mem = d->group_members + g0;
        const ptrdiff_t k = d->group_start[g + 1] - g0;
        double *lu = d->lu_store + d->lu_offset[g];
        ptrdiff_t *piv = d->lu_piv + g0;
        int same = d->lu_valid[g];
        for (ptrdiff_t i = 0; same && i < k; ++i) same = d->lu_tangent[g0 + i] == t[mem[i]];
        if (!same) {
            for (ptrdiff_t i = 0; i < k; ++i) {
                const double ti = t[mem[i]];
                d->lu_tangent[g0 + i] = ti;
                for (ptrdiff_t j = 0; j < k; ++j) lu[i * k + j] = ti * d->S[mem[i] * n + mem[j]];
                lu[i * k + i] += 1.0;
            }
            d->lu_valid[g] = 0;
            if (lu_factor(lu, k, piv)) return 1;
            d->lu_valid[g] = 1;
        }
        for (ptrdiff_t i = 0; i < k; ++i) b[i] = rhs[mem[i]];
        lu_apply(lu, k, piv, b);
        for (ptrdiff_t i = 0; i < k; ++i) out[mem[i]] = b[i];
    }
    return 0;
}

static ptrdiff_t coupled_block(driver *d, ptrdiff_t na, ptrdiff_t *nc_out);

/* The tracked bridge's contacts (the active wheels at xa, offa): element, Hermite weights
 * and DOFs as RailInterpolator.locate_checked and .dofs, their rows in T, and their
 * flexibility G (na, na) into g_rail as ModalTrackHHT.contact_flexibility. */
static void track_contacts(driver *d, ptrdiff_t na)
{
    track_side *t = d->track;
    for (ptrdiff_t a = 0; a < na; ++a) {
        double xc = d->xa[a] < t->x_lo ? t->x_lo : d->xa[a];
        if (xc > t->x_hi) xc = t->x_hi;
        const double key = xc + d->offa[a];
        ptrdiff_t lo = 0, hi = t->n_keys; /* searchsorted(keys, key, side="right") */
        while (lo < hi) {
            const ptrdiff_t mid = lo + (hi - lo) / 2;
            if (t->keys[mid] <= key) lo = mid + 1;
            else hi = mid;
        }
        const double u = xc - t->x0_rows[lo];
        const double pw[4] = {1.0, u, u * u, u * u * u};
        const double *c = t->coef + lo * 16;
        for (int j = 0; j < 4; ++j) {
            double w = 0.0;
            for (int k = 0; k < 4; ++k) w += pw[k] * c[4 * k + j];
            t->weights[4 * a + j] = w;
        }
        const ptrdiff_t node = lo - 1 < 0 ? t->n_keys : lo - 1;
        for (int j = 0; j < 4; ++j) {
            const ptrdiff_t dof = t->elem_dofs[4 * node + j];
            t->dofs[4 * a + j] = dof;
            t->rows[4 * a + j] = t->row_of[dof];
        }
    }
    const int same_n = na == t->prev_na;
    for (ptrdiff_t a = 0; a < na; ++a) {
        int ch = !same_n;
        for (int j = 0; j < 4 && !ch; ++j) ch = t->prev_rows[4 * a + j] != t->rows[4 * a + j];
        t->changed[a] = (unsigned char)ch;
    }
    memcpy(t->prev_rows, t->rows, (size_t)(4 * na) * sizeof *t->rows);
    t->prev_na = na;
    if (na)
        t->flexibility(na, t->n_rail, t->T, t->flex_scale, t->rows, t->weights, t->changed,
                       t->blocks, d->g_rail);
}

/* The wheels on the bridge, their mode shapes (or track contacts), G_rail and the coupled
 * block of this step; returns the number of active wheels, -1 if the kernel refused them. */
static ptrdiff_t begin_step(driver *d, const double *x, ptrdiff_t *nc_out)
{
    const ptrdiff_t n = d->n, m = d->m;
    ptrdiff_t na = 0;
    for (ptrdiff_t i = 0; i < n; ++i)
        if (x[i] >= d->lo && x[i] <= d->hi) {
            d->active[na] = i;
            d->xa[na] = x[i];
            d->offa[na] = d->offsets[i];
            ++na;
        }
    if (d->track) {
        track_contacts(d, na);
        return coupled_block(d, na, nc_out);
    }
    if (na && d->mode_shapes(d->table, na, d->xa, d->offa, d->psi, d->same)) return -1;
    /* G_rail = psi diag(flex) psi^T: over the distinct contacts (an axle's wheels on rails
     * of one line share theirs), (psi sqrt(flex)) (psi sqrt(flex))^T */
    ptrdiff_t k = 0;
    for (ptrdiff_t a = 0; a < na; ++a) {
        const ptrdiff_t sa = d->same[a];
        if (sa == a) {
            const double *restrict pa = d->psi + a * m;
            double *restrict q = d->phi_d + k * m;
            for (ptrdiff_t j = 0; j < m; ++j) q[j] = pa[j] * d->sqrt_flex[j];
            d->rep_row[k] = a;
            d->rep[a] = k++;
        } else d->rep[a] = sa < 0 ? -1 : d->rep[sa];
    }
    d->n_distinct = k;
    if (k && d->dsyrk) {
        const int ki = (int)k, mi = (int)m;
        const double one = 1.0, zero = 0.0;
        d->dsyrk("U", "T", &ki, &mi, &one, d->phi_d, &mi, &zero, d->g_d, &ki);
    } else
        for (ptrdiff_t j = 0; j < k; ++j)
            for (ptrdiff_t i = 0; i <= j; ++i) {
                const double *restrict pi = d->phi_d + i * m, *restrict pj = d->phi_d + j * m;
                double acc[4] = {0.0, 0.0, 0.0, 0.0};
                ptrdiff_t q = 0;
                for (; q + 4 <= m; q += 4)
                    for (int l = 0; l < 4; ++l) acc[l] += pi[q + l] * pj[q + l];
                double g = (acc[0] + acc[1]) + (acc[2] + acc[3]);
                for (; q < m; ++q) g += pi[q] * pj[q];
                d->g_d[j * k + i] = g;
            }
    for (ptrdiff_t a = 0; a < na; ++a) {
        const ptrdiff_t ra = d->rep[a];
        for (ptrdiff_t b = 0; b <= a; ++b) {
            const ptrdiff_t rb = d->rep[b];
            double g = 0.0;
            if (ra >= 0 && rb >= 0) g = ra <= rb ? d->g_d[rb * k + ra] : d->g_d[ra * k + rb];
            d->g_rail[a * na + b] = g;
            d->g_rail[b * na + a] = g;
        }
    }
    return coupled_block(d, na, nc_out);
}

/* The groups the bridge couples (with na active wheels and their G_rail) and their block
 * S + G_rail; returns na. */
static ptrdiff_t coupled_block(driver *d, ptrdiff_t na, ptrdiff_t *nc_out)
{
    const ptrdiff_t n = d->n;
    /* the groups the bridge couples, their wheels in ascending order */
    memset(d->group_coupled, 0, (size_t)d->n_groups);
    for (ptrdiff_t a = 0; a < na; ++a) d->group_coupled[d->group_of[d->active[a]]] = 1;
    ptrdiff_t nc = 0;
    for (ptrdiff_t i = 0; i < n; ++i)
        if (d->group_coupled[d->group_of[i]]) d->coupled[nc++] = i;
    if (nc) {
        ptrdiff_t *pos = (ptrdiff_t *)d->work; /* wheel -> row in the coupled block */
        for (ptrdiff_t i = 0; i < nc; ++i) {
            const ptrdiff_t wi = d->coupled[i];
            for (ptrdiff_t j = 0; j < nc; ++j) d->gc[i * nc + j] = d->S[wi * n + d->coupled[j]];
        }
        ptrdiff_t r = 0;
        for (ptrdiff_t a = 0; a < na; ++a) {
            while (d->coupled[r] != d->active[a]) ++r;
            pos[a] = r;
        }
        for (ptrdiff_t a = 0; a < na; ++a)
            for (ptrdiff_t b = 0; b < na; ++b) d->gc[pos[a] * nc + pos[b]] += d->g_rail[a * na + b];
    }
    *nc_out = nc;
    return na;
}

/* The track's load vector (n_dof) of forces f on the active wheels: -f spread on each
 * contact's DOFs by its Hermite weights. */
static void track_load(const driver *d, ptrdiff_t na, const double *f, double *load)
{
    const track_side *t = d->track;
    memset(load, 0, (size_t)t->n_dof * sizeof *load);
    for (ptrdiff_t a = 0; a < na; ++a) {
        const double fa = -f[d->active[a]];
        for (int j = 0; j < 4; ++j) load[t->dofs[4 * a + j]] += t->weights[4 * a + j] * fa;
    }
}

/* The tracked bridge with forces f on the active wheels (-f on the track): the full step
 * (first evaluation of the step) or the lazy repeat; the rail displacement under them in wa. */
static void track_evaluate(driver *d, ptrdiff_t na, const double *f, int first)
{
    track_side *t = d->track;
    if (first) {
        track_load(d, na, f, t->fload);
        for (ptrdiff_t a = 0; a < na; ++a) t->full_force[a] = -f[d->active[a]];
        t->step(t->table, t->u, t->v, t->a, t->bed, t->load, t->fload, t->fu, t->fv, t->fa,
                t->fbed);
        for (ptrdiff_t a = 0; a < na; ++a) {
            double w = 0.0;
            for (int j = 0; j < 4; ++j) w += t->fu[t->dofs[4 * a + j]] * t->weights[4 * a + j];
            t->w_full[a] = w;
            d->wa[a] = w;
        }
        t->pending = 0;
        return;
    }
    for (ptrdiff_t a = 0; a < na; ++a) t->change[a] = -f[d->active[a]] - t->full_force[a];
    for (ptrdiff_t a = 0; a < na; ++a) {
        const double *g = d->g_rail + a * na;
        double du = 0.0;
        for (ptrdiff_t b = 0; b < na; ++b) du += g[b] * t->change[b];
        d->wa[a] = t->w_full[a] + du;
    }
    t->pending = 1;
}

static void swap_ptr(double **x, double **y)
{
    double *tmp = *x;
    *x = *y;
    *y = tmp;
}

/* The step is done with forces f: the full step's state (corrected for the last repeat's
 * force change) and its load become the state at t_n. */
static void track_finish(driver *d, ptrdiff_t na, const double *f)
{
    track_side *t = d->track;
    if (t->pending) {
        const double scale = 1.0 + t->alpha;
        ptrdiff_t k = 0;
        for (ptrdiff_t a = 0; a < na; ++a)
            for (int j = 0; j < 4; ++j) {
                const ptrdiff_t dof = t->dofs[4 * a + j];
                if (dof < t->nb) continue; /* a fixed DOF's slot: weight 0 on DOF 0 */
                t->c_rows[k] = t->row_of[dof];
                t->c_tdof[k] = dof - t->nb;
                t->c_vals[k] = scale * t->weights[4 * a + j] * t->change[a];
                ++k;
            }
        t->correct(t->table, t->Y, k, t->c_rows, t->c_tdof, t->c_vals, t->fu, t->fv, t->fa,
                   t->fbed);
        track_load(d, na, f, t->fload);
        t->pending = 0;
    }
    swap_ptr(&t->u, &t->fu);
    swap_ptr(&t->v, &t->fv);
    swap_ptr(&t->a, &t->fa);
    swap_ptr(&t->bed, &t->fbed);
    swap_ptr(&t->load, &t->fload);
}

static int finish_evaluation(driver *d, const double *z, const double *r, const double *w,
                             double *delta, double *h, double *tang);

/* One evaluation with input forces f: vehicle step, bridge step, rail displacement, the
 * penetration and the law. 0 or -1 (d->err set). */
static int evaluate(driver *d, ptrdiff_t na, const double *f, double t_fmu, const double *r,
                    double *z, double *vz, double *w, double *delta, double *h, double *tang,
                    int first)
{
    const ptrdiff_t n = d->n, m = d->m;
    for (ptrdiff_t i = 0; i < n; ++i) d->in_buf[i] = d->in_scale[i] == 1.0 ? f[i] : f[i] / d->in_scale[i];
    int st = d->set_real(d->component, d->in_vr, (size_t)n, d->in_buf);
    if (st > 1) return fail_call(d, CALL_SET_REAL, st);
    st = d->do_step(d->component, t_fmu, d->dt, 1);
    if (st > 1) return fail_call(d, CALL_DO_STEP, st);
    st = d->get_real(d->component, d->out_vr, (size_t)d->n_out, d->out_buf);
    if (st > 1) return fail_call(d, CALL_GET_REAL, st);
    if (d->check_outputs)
        for (ptrdiff_t k = 0; k < d->n_out; ++k)
            if (!isfinite(d->out_buf[k] * d->out_scale[k])) {
                d->err = DRV_FMU_OUTPUT;
                d->err_index = k;
                d->err_value = d->out_buf[k];
                return -1;
            }
    for (ptrdiff_t i = 0; i < n; ++i) {
        z[i] = d->out_buf[d->z_off + i] * d->out_scale[d->z_off + i];
        vz[i] = d->out_buf[d->v_off + i] * d->out_scale[d->v_off + i];
    }
    /* the bridge: modal load of -f on the active contacts, HHT update */
    for (ptrdiff_t a = 0; a < na; ++a)
        if (!isfinite(f[d->active[a]])) {
            d->err = DRV_BRIDGE;
            return -1;
        }
    if (d->track) {
        track_evaluate(d, na, f, first);
        for (ptrdiff_t i = 0; i < n; ++i) w[i] = 0.0;
        for (ptrdiff_t a = 0; a < na; ++a) w[d->active[a]] = d->wa[a];
        return finish_evaluation(d, z, r, w, delta, h, tang);
    }
    double *load = d->z + 4 * m;
    const ptrdiff_t k = d->n_distinct;
    for (ptrdiff_t j = 0; j < k; ++j) d->f_d[j] = 0.0;
    for (ptrdiff_t a = 0; a < na; ++a)
        if (d->rep[a] >= 0) d->f_d[d->rep[a]] -= f[d->active[a]];
    for (ptrdiff_t q = 0; q < m; ++q) load[q] = 0.0;
    for (ptrdiff_t j = 0; j < k; ++j) {
        const double fj = d->f_d[j];
        const double *restrict p = d->psi + d->rep_row[j] * m;
        for (ptrdiff_t q = 0; q < m; ++q) load[q] += fj * p[q];
    }
    d->hht_step(m, d->transition, d->z, d->znew);
    memcpy(d->z, d->znew, (size_t)(3 * m) * sizeof *d->z);
    memcpy(d->z + 3 * m, load, (size_t)m * sizeof *d->z);
    for (ptrdiff_t j = 0; j < k; ++j) {
        const double *restrict p = d->psi + d->rep_row[j] * m;
        double acc[4] = {0.0, 0.0, 0.0, 0.0};
        ptrdiff_t q = 0;
        for (; q + 4 <= m; q += 4)
            for (int l = 0; l < 4; ++l) acc[l] += p[q + l] * d->z[q + l];
        double v = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        for (; q < m; ++q) v += p[q] * d->z[q];
        d->wa[j] = v;
    }
    for (ptrdiff_t i = 0; i < n; ++i) w[i] = 0.0;
    for (ptrdiff_t a = 0; a < na; ++a) w[d->active[a]] = d->rep[a] >= 0 ? d->wa[d->rep[a]] : 0.0;
    return finish_evaluation(d, z, r, w, delta, h, tang);
}

/* The penetration delta0 + w + r - z and the contact law. */
static int finish_evaluation(driver *d, const double *z, const double *r, const double *w,
                             double *delta, double *h, double *tang)
{
    const ptrdiff_t n = d->n;
    for (ptrdiff_t i = 0; i < n; ++i) {
        delta[i] = d->delta0[i] + w[i] + r[i] - z[i];
        if (!isfinite(delta[i])) {
            d->err = DRV_NON_FINITE;
            d->err_index = i;
            return -1;
        }
    }
    for (ptrdiff_t i = 0; i < n; ++i) contact_law(d, i, delta[i], &h[i], &tang[i]);
    return 0;
}

/* |new - old| <= abs + rel |new| for every component; worst component and its change. */
static int measure(ptrdiff_t n, const double *old, const double *new_, double tol_abs,
                   double tol_rel, double *norm, ptrdiff_t *worst)
{
    double best = -1.0;
    ptrdiff_t w = 0;
    for (ptrdiff_t i = 0; i < n; ++i) {
        const double scaled = fabs(new_[i] - old[i]) / (tol_abs + tol_rel * fabs(new_[i]));
        if (scaled > best) { /* argmax: the first of equal maxima */
            best = scaled;
            w = i;
        }
    }
    *worst = w;
    *norm = fabs(new_[w] - old[w]);
    return best <= 1.0;
}

ptrdiff_t cosim_driver_block(driver *d, ptrdiff_t rows, block *out)
{
    const ptrdiff_t n = d->n, m = d->m, p = d->n_obs;
    double *f = d->work, *fnew = d->work + n, *tang = d->work + 2 * n, *pred = d->work + 3 * n;
    double *y = d->work + 5 * n, *h = d->work + 6 * n, *tmp = d->work + 7 * n;
    d->err = DRV_OK;
    for (ptrdiff_t s = 0; s < rows; ++s) {
        const double *x = out->x + s * n, *r = out->r + s * n;
        double *z = out->z + s * n, *vz = out->vz + s * n, *w = out->w_rail + s * n;
        double *delta = out->penetration + s * n;
        ptrdiff_t nc = 0;
        const ptrdiff_t na = begin_step(d, x, &nc); /* (uses the work array as scratch) */
        if (na < 0) {
            d->err = DRV_BRIDGE;
            return s;
        }
        for (ptrdiff_t i = 0; i < n; ++i)
            f[i] = d->linear && d->step > 0 ? clamp_low(2.0 * d->forces[i] - d->previous[i])
                                            : d->forces[i];
        int st = d->get_state(d->component, &d->fmu_state);
        if (st > 1) {
            fail_call(d, CALL_GET_STATE, st);
            return s;
        }
        if (!d->track) memcpy(d->zsave, d->z, (size_t)(4 * m) * sizeof *d->z);
        const double t_fmu = clock_time(d);
        int have_pred = 0, done = 0;
        double f_norm = 0.0;
        ptrdiff_t f_worst = 0, it;
        for (it = 1; it <= d->max_iterations; ++it) {
            if (it > 1) {
                st = d->set_state(d->component, d->fmu_state);
                if (st > 1) {
                    fail_call(d, CALL_SET_STATE, st);
                    return s;
                }
                if (!d->track) memcpy(d->z, d->zsave, (size_t)(4 * m) * sizeof *d->z);
            }
            if (evaluate(d, na, f, t_fmu, r, z, vz, w, delta, h, tang, it == 1)) return s;
            const int conv_f = measure(n, f, h, d->f_abs, d->f_rel, &f_norm, &f_worst);
            int conv_d = 1;
            if (have_pred) {
                double dn;
                ptrdiff_t dw;
                conv_d = measure(n, pred, delta, d->d_abs, d->d_rel, &dn, &dw);
            }
            if (conv_f && conv_d) {
                done = 1;
                break;
            }
            for (ptrdiff_t i = 0; i < n; ++i) tmp[i] = h[i] - f[i];
            if (newton_solve(d, nc, tang, tmp, y)) {
                d->err = DRV_SINGULAR;
                return s;
            }
            for (ptrdiff_t i = 0; i < n; ++i) {
                fnew[i] = clamp_low(f[i] + y[i]);
                tmp[i] = fnew[i] - f[i];
            }
            flex_matvec(d, na, tmp, y);
            for (ptrdiff_t i = 0; i < n; ++i) {
                pred[i] = delta[i] - y[i];
                f[i] = fnew[i];
            }
            have_pred = 1;
        }
        if (!done) {
            d->err = DRV_NOT_CONVERGED;
            d->err_index = f_worst;
            d->err_norm = f_norm;
            return s;
        }
        /* the step is done: both sides' time, the outputs */
        if (d->track) track_finish(d, na, f);
        d->clock_n += 1;
        d->bridge_time += d->dt;
        d->step += 1;
        memcpy(d->previous, d->forces, (size_t)n * sizeof *f);
        memcpy(d->forces, f, (size_t)n * sizeof *f);
        memcpy(out->forces + s * n, f, (size_t)n * sizeof *f);
        out->iterations[s] = (int)it;
        out->residual[s] = f_norm;
        for (ptrdiff_t j = 0; j < p; ++j) {
            const double *restrict phi = d->phi_obs + j * m;
            for (int q = 0; q < 3; ++q) {
                const double *restrict st_q =
                    d->track ? (q == 0 ? d->track->u : q == 1 ? d->track->v : d->track->a)
                             : d->z + q * m;
                double v = 0.0;
                for (ptrdiff_t k = 0; k < m; ++k) v += phi[k] * st_q[k];
                out->obs[(s * 3 + q) * p + j] = v;
            }
        }
        if (d->n_car) {
            st = d->get_real(d->component, d->car_vr, (size_t)d->n_car, d->car_buf);
            if (st > 1) {
                fail_call(d, CALL_GET_CARS, st);
                return s;
            }
            for (ptrdiff_t k = 0; k < d->n_car; ++k) {
                const double v = d->car_buf[k] * d->car_scale[k];
                if (d->check_outputs && !isfinite(v)) {
                    d->err = DRV_CAR_OUTPUT;
                    d->err_index = k;
                    d->err_value = d->car_buf[k];
                    return s;
                }
                out->cars[s * d->n_car + k] = v;
            }
        }
    }
    return rows;
}

/* sizeof(driver), offsetof(driver, n_distinct), sizeof(block), sizeof(track_side): the Python side checks its
 * ctypes declarations against these before the first call. */
void cosim_driver_layout(ptrdiff_t *out)
{
    out[0] = (ptrdiff_t)sizeof(driver);
    out[1] = (ptrdiff_t)offsetof(driver, n_distinct);
    out[2] = (ptrdiff_t)sizeof(block);
    out[3] = (ptrdiff_t)sizeof(track_side);
}
