/* One substep of N robots: the lean loop of _lean_stride.run_stride, compiled.
 *
 * The vector env's optional kernel (rhex_gym/_substep_kernel.py compiles and loads it; without
 * a C compiler the vector env uses its numpy substep). Per robot it does what one iteration of
 * run_stride's loop does before cpSpaceStep, with the same arithmetic in the same order:
 * dynamics.leg_step for both legs (Eqs. 1-7 of the paper, and the granular and slip laws of
 * rhex_gym/dynamics.py) and dynamics.belly_force. atan2 and sqrt are libm's, as Python's math
 * module uses, so a robot here follows the single env bit for bit
 * (tests/test_vector_env.py). Compile without -ffast-math and with -ffp-contract=off: a fused
 * multiply-add would round differently from Python.
 *
 * Arrays follow rhex_gym/vector_sim.py: legs (2, N) as leg j of robot r at j * N + r; body k
 * of pymunk's block at row k of pv (x, y, vx, vy) and of force (fx, fy): bodies 0..N-1, first
 * feet N..2N-1, second feet 2N..3N-1. Bool arrays are numpy's one-byte bools.
 */
#include <math.h>
#include <stdint.h>

#define N_LAW 7
#define PI 3.141592653589793 /* math.pi */
#define TWO_PI (2.0 * PI)

typedef struct {
    /* constants, as VectorSim.constants computes them from RobotParams, in SI units (s, m,
     * kg, N, N m, rad); e.g. dt [s], m_dt = foot mass / dt [kg/s], ts stall torque [N m] */
    double dt, mu, nkp, nk, nmu, l0, kd, ts, ts2, ts_wnl, wnl, rloss, m_dt, a, a1, dtg, mg;
    double belly, kb, cb, mub, mb_dt, fall_height, clearance;
    int64_t n, every, n_gaits, n_seg;
    /* pymunk's bodies: row strides in doubles */
    double *pv;
    int64_t pv_stride;
    double *force;
    int64_t force_stride;
    /* the clocks, (n_max, 2, G); robot r plays column gidx[r] for n_sub[r] substeps */
    const double *ref_a, *ref_s;
    const int64_t *gidx, *n_sub;
    /* tracks: ends, belly_lo, belly_hi (N, S); laws (N, S, 7); last (N,) */
    const double *ends, *laws, *belly_lo, *belly_hi;
    const int64_t *last;
    /* contact state per leg (2, N) */
    uint8_t *inc, *yd, *sl, *sw;
    int64_t *td;
    double *hx, *kg, *mug, *muc, *fb, *kh, *kx, *vis, *h;
    /* per robot (N,): what the stride returns */
    uint8_t *active, *fell;
    int64_t *n_done, *slips, *bellies;
    double *energy, *min_fy;
    double *saved;   /* (3, N, 4): the state of a robot when its stride ends */
    double *samples; /* (n_max / every, 4, N): (e_1, e_2, tau_1, tau_2) */
    int64_t *landed; /* (2N,): bodies whose vx a touchdown set in the last substep */
    int64_t n_active;
} rhex_batch;

/* The forces of one leg on its foot (lx, ly) and the ground's on the foot (gx, gy);
 * e: hip angle error [rad], tau: hip torque [N m]; returns 1 while the foot slips. */
static int leg_step(rhex_batch *b, int64_t q, int64_t r, double *row, double bx, double by,
                    double bvx, double bvy, double ref_a, double ref_s, double *lx, double *ly,
                    double *gx, double *gy, double *e_out, double *tau_out, double *energy,
                    double *min_fy, int64_t *n_landed) {
    const double dt = b->dt, mu = b->mu, m_dt = b->m_dt, mg = b->mg, kd = b->kd, ts = b->ts;
    const double wnl = b->wnl, nmu = b->nmu;
    double ax = row[0], ay = row[1], avx = row[2], avy = row[3];
    ax += avx * dt;  /* predicted positions (what pymunk's position update will give) */
    ay += avy * dt;
    double h = b->h[q];
    if (ay < h && !b->inc[q]) { /* touchdown, located within the substep */
        b->inc[q] = 1;
        double frac = avy < 0.0 ? (ay - h) / (avy * dt) : 0.0;
        if (frac > 1.0) frac = 1.0;
        double hxn = ax - frac * avx * dt;
        avx = avx - frac * avx;
        row[2] = avx;
        b->landed[(*n_landed)++] = q + b->n;
        ax = hxn;
        b->hx[q] = hxn;
        /* Track.segment_index: bisect_right over the ends, then the last segment */
        const double *ends = b->ends + r * b->n_seg;
        int64_t s = 0;
        while (s < b->n_seg && !(hxn < ends[s])) s++;
        if (s > b->last[r]) s = b->last[r];
        const double *law = b->laws + (r * b->n_seg + s) * N_LAW;
        b->kg[q] = law[0]; b->mug[q] = law[1]; b->muc[q] = law[2]; b->fb[q] = law[3];
        b->kh[q] = law[4]; b->kx[q] = law[5]; b->vis[q] = law[6];
        if (b->sw[q]) {
            b->td[q] += 1;
            b->sw[q] = 0;
        }
    }
    double rx = ax - bx, ry = ay - by, wx = avx - bvx, wy = avy - bvy;
    double length = sqrt(rx * rx + ry * ry);
    double ux = rx / length, uy = ry / length;
    double speed = (uy * wx - ux * wy) / length;
    double e = atan2(-rx, -ry) - ref_a;
    if (e >= PI) e -= TWO_PI;
    else if (e < -PI) e += TWO_PI;
    double fs = b->nk * (length - b->l0);
    double uvb = ux * bvx + uy * bvy;
    double t, hi, pw, ft, f0x, f0y, fd;
    if (ay >= h) { /* swing: implicit PD and back-EMF on the hip speed */
        b->inc[q] = 0;
        b->sl[q] = 0;
        b->yd[q] = 0;
        if (ay > b->clearance) {
            b->sw[q] = 1;
            h = b->h[q] = 0.0;
        }
        double inertia_dt = m_dt * length * length;
        double base = inertia_dt * speed + mg * ux * length;
        double pd0 = b->nkp * e + kd * ref_s;
        double wn = (base + pd0) / (inertia_dt + kd);
        t = pd0 - kd * wn;
        hi = ts - ts * wn / wnl;
        if (t > hi) {
            wn = (base + ts) / (inertia_dt + b->ts_wnl);
            t = ts - ts * wn / wnl;
        } else if (t < hi - b->ts2) {
            wn = (base - ts) / (inertia_dt + b->ts_wnl);
            t = -ts - ts * wn / wnl;
        }
        pw = t * speed + t * t * b->rloss;
        if (pw > 0.0) *energy += pw;
        ft = t / length;
        f0x = fs * ux + ft * uy;
        f0y = fs * uy - ft * ux;
        double uvn = (ux * avx + uy * avy + (ux * f0x + uy * f0y) / m_dt - b->dtg * uy
                      + b->a * uvb) / b->a1;
        fd = nmu * (uvn - uvb);
        *lx = f0x + fd * ux;
        *ly = f0y + fd * uy;
        *gx = 0.0;
        *gy = 0.0;
        if (ay < 0.0 && avy > 0.0) *gy = -b->vis[q] * avy; /* suction out of soil */
        *e_out = e;
        *tau_out = t;
        return 0;
    }
    /* stance: PD on the measured speed, clipped to the motor's envelope */
    hi = ts - ts * speed / wnl;
    double lo = hi - b->ts2;
    t = b->nkp * e - kd * (speed - ref_s);
    if (t > hi) t = hi;
    else if (t < lo) t = lo;
    pw = t * speed + t * t * b->rloss;
    if (pw > 0.0) *energy += pw;
    ft = t / length;
    f0x = fs * ux + ft * uy;
    f0y = fs * uy - ft * ux;
    if (ay < *min_fy) *min_fy = ay;
    if (b->sl[q]) b->hx[q] = ax;
    const double kg = b->kg[q], fbr = b->fb[q], kh = b->kh[q], vis = b->vis[q];
    const double muc = b->muc[q];
    double mug = b->mug[q];
    double vxn = (b->hx[q] - ax) / dt;
    double muy = mu * uy;
    double cross = muy * ux * vxn;
    double den = m_dt + muy * uy;
    double rest = m_dt * avy - mg + f0y + muy * uvb;
    double spring = -kg * (ay - h);
    double vyn = (rest - cross + spring) / (den + mug);
    double fy = spring - mug * vyn;
    if (fy < 0.0) { /* the ground never pulls */
        mug = spring = fy = 0.0;
        vyn = (rest - cross) / den;
    }
    b->yd[q] = 0;
    if (fy > fbr - kh * h) { /* granular ground yields */
        b->yd[q] = 1;
        double hn = (fbr + kg * ay) / (kg + kh);
        if (hn < h) h = b->h[q] = hn;
        spring = fbr - kh * h;
        mug = vis;
        vyn = (rest - cross + spring) / (den + mug);
        fy = spring - mug * vyn;
    }
    fd = nmu * (ux * vxn + uy * vyn - uvb);
    double l_x = f0x + fd * ux, l_y = f0y + fd * uy;
    double fx = m_dt * (vxn - avx) - l_x;
    int slip = 0;
    double hold = muc * fy - b->kx[q] * h;
    if (muc < INFINITY && fabs(fx) > hold) { /* slip: slide at the hold limit */
        slip = 1;
        fx = copysign(hold, fx);
        double a00 = m_dt + mu * ux * ux + vis;
        double a01 = mu * ux * uy;
        double a11 = den + mug;
        double b0 = m_dt * avx + f0x + mu * ux * uvb + fx;
        double b1 = rest + spring;
        double det = a00 * a11 - a01 * a01;
        vxn = (b0 * a11 - a01 * b1) / det;
        vyn = (a00 * b1 - a01 * b0) / det;
        fx = fx - vis * vxn;
        fy = spring - mug * vyn;
        if (fy < 0.0) fy = 0.0;
        fd = nmu * (ux * vxn + uy * vyn - uvb);
        l_x = f0x + fd * ux;
        l_y = f0y + fd * uy;
        b->hx[q] = ax;
    }
    b->sl[q] = (uint8_t)slip;
    *lx = l_x;
    *ly = l_y;
    *gx = fx;
    *gy = fy;
    *e_out = e;
    *tau_out = t;
    return slip;
}

/* Whether penetrable ground lies under the belly of robot r at body x (Track.penetrable_near). */
static int belly_on_soil(const rhex_batch *b, int64_t r, double x) {
    const double *lo = b->belly_lo + r * b->n_seg, *hi = b->belly_hi + r * b->n_seg;
    for (int64_t s = 0; s < b->n_seg; s++)
        if (lo[s] < x && x < hi[s]) return 1;
    return 0;
}

/* Substep i of every active robot: a robot whose stride ends at i, or whose body falls below
 * fall_height, leaves the active set (its state saved, its forces zeroed); the others get their
 * forces. Returns how many feet touched down (their bodies listed in landed). */
int64_t rhex_substep(rhex_batch *b, int64_t i) {
    const int64_t n = b->n, g = b->n_gaits;
    const double dt = b->dt;
    const int record = (i + 1) % b->every == 0;
    int64_t n_landed = 0;
    for (int64_t r = 0; r < n; r++) {
        if (!b->active[r]) continue;
        double *body = b->pv + r * b->pv_stride;
        double *foot1 = b->pv + (n + r) * b->pv_stride;
        double *foot2 = b->pv + (2 * n + r) * b->pv_stride;
        double bvx = body[2], bvy = body[3];
        double bx = body[0] + bvx * dt, by = body[1] + bvy * dt;
        int down = by < b->fall_height;
        if (i == b->n_sub[r] || down) { /* the stride ends, or the robot fell */
            b->fell[r] = (uint8_t)(down && b->n_sub[r] != i);
            b->n_done[r] = i;
            for (int64_t k = 0; k < 3; k++) {
                const double *src = b->pv + (k * n + r) * b->pv_stride;
                double *dst = b->saved + (k * n + r) * 4;
                double *f = b->force + (k * n + r) * b->force_stride;
                for (int c = 0; c < 4; c++) dst[c] = src[c];
                f[0] = f[1] = 0.0;
            }
            b->active[r] = 0;
            b->n_active -= 1;
            continue;
        }
        const int64_t col = (i * 2) * g + b->gidx[r];
        double l1x, l1y, g1x, g1y, e1, t1, l2x, l2y, g2x, g2y, e2, t2;
        double energy = b->energy[r], min_fy = b->min_fy[r];
        int slip1 = leg_step(b, r, r, foot1, bx, by, bvx, bvy, b->ref_a[col], b->ref_s[col],
                             &l1x, &l1y, &g1x, &g1y, &e1, &t1, &energy, &min_fy, &n_landed);
        int slip2 = leg_step(b, n + r, r, foot2, bx, by, bvx, bvy, b->ref_a[col + g],
                             b->ref_s[col + g], &l2x, &l2y, &g2x, &g2y, &e2, &t2, &energy,
                             &min_fy, &n_landed);
        b->energy[r] = energy;
        b->min_fy[r] = min_fy;
        if (slip1 || slip2) b->slips[r] += 1;
        double *fb = b->force + r * b->force_stride;
        double *fa = b->force + (n + r) * b->force_stride;
        double *fc = b->force + (2 * n + r) * b->force_stride;
        double fbx = -l1x + -l2x, fby = -l1y + -l2y;
        fa[0] = l1x + g1x;
        fa[1] = l1y + g1y;
        fc[0] = l2x + g2x;
        fc[1] = l2y + g2y;
        if (by < b->belly && belly_on_soil(b, r, bx)) { /* the belly on soil */
            double pen = b->kb * (b->belly - by) - b->cb * bvy;
            if (pen > 0.0) {
                b->bellies[r] += 1;
                double stop = b->mb_dt * fabs(bvx);
                double drag = b->mub * pen;
                if (drag > stop) drag = stop;
                fbx = fbx + -copysign(drag, bvx);
                fby = fby + pen;
            }
        }
        fb[0] = fbx;
        fb[1] = fby;
        if (record) {
            double *row = b->samples + ((i + 1) / b->every - 1) * 4 * n + r;
            row[0] = e1;
            row[n] = e2;
            row[2 * n] = t1;
            row[3 * n] = t2;
        }
    }
    return n_landed;
}
