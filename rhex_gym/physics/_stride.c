/* The stride kernel: the substeps of one stride of N robots in one pymunk Space.
 *
 * Per substep and active robot it computes what dynamics.leg_step gives for both legs (the
 * paper's Eqs. 1-7, and the granular, viscoplastic and slip laws of rhex_gym/dynamics.py) and
 * dynamics.belly_force, writes the forces into the robot's Chipmunk bodies, and then steps the
 * Space once through cpSpaceStep's address: pymunk stays the integrator. The arithmetic is the
 * reference's (rhex_gym/reference_loop.py), operation for operation and in the same order;
 * atan2 and sqrt are libm's, as Python's math module uses, and the build turns off fused
 * multiply-adds (-ffp-contract=off), so a robot follows the reference bit for bit
 * (tests/test_kernel.py). A division by zero, where Python raises ZeroDivisionError, ends
 * the robot's stride as diverged at the same point.
 *
 * Built at install by rhex_gym/_stride_build.py (cffi); driven by rhex_gym/stride_sim.py.
 * A second, short loop (rhex_stride_obs) turns a stride's trace samples into the proprioceptive
 * observation for the vector env, as the numpy of env.py and sim.py does (the oracle).
 * Arrays: legs (2, N), leg j of robot r at j * N + r; body k of the 3N bodies: 0..N-1 the
 * bodies, N..2N-1 the first feet, 2N..3N-1 the second feet; body[k] points at its cpBody's
 * p.x, followed by p.y, v.x, v.y, f.x, f.y. Bools are numpy's one-byte bools.
 */
#include <math.h>
#include <stdint.h>

#define N_LAW 7 /* (k_g, mu_g, mu_c, F_b, k_z, k_x, c): Segment.contact_law() */
#define PI 3.141592653589793 /* math.pi */
#define TWO_PI (2.0 * PI)

/* One robot's constants, computed from its RobotParams by stride_sim.robot_constants, in SI
 * units: e.g. m_dt = foot mass / dt [kg/s], ts = stall torque [N m], nkp = -Kp [N m/rad]. */
typedef struct {
    double mu, nkp, nk, l0, kd, ts, ts2, ts_wnl, wnl, rloss, m_dt, a, a1, dtg, mg;
    double belly, kb, cb, mub, mb_dt;
} rhex_robot;

typedef void (*rhex_space_step)(void *space, double dt);

typedef struct {
    double dt, fall_height, clearance; /* [s], [m], [m] */
    int64_t n, every, n_gaits, n_seg;
    const rhex_robot *robot;           /* (N,) */
    double *const *body;               /* (3N,) pointers into the cpBodies */
    void *space;
    rhex_space_step space_step;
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
    uint8_t *active, *fell, *diverged;
    int64_t *n_done, *slips, *bellies;
    double *energy, *min_fy; /* energy: sum of max(P, 0) over substeps [W] */
    double *saved;   /* (3, N, 4): a robot's (x, y, vx, vy) when its stride ends */
    double *samples; /* (n_max / every, 4, N): (e_1, e_2, tau_1, tau_2) */
    int64_t n_active;
} rhex_batch;

/* Python's float division: a zero divisor raises ZeroDivisionError there; here the leg step
 * returns -1 at the same point, with the contact state changed as far as Python got. */
#define DIV(out, num, den)                 \
    do {                                   \
        const double den_ = (den);         \
        if (den_ == 0.0) return -1;        \
        (out) = (num) / den_;              \
    } while (0)

typedef struct {
    double lx, ly, gx, gy; /* the leg's force on the foot, the ground's on the foot [N] */
    double e, tau;         /* hip angle error [rad], hip torque [N m] */
    double vx;             /* the foot's horizontal velocity after a touchdown [m/s] */
    int landed, slip;
} leg_out;

/* dynamics.leg_step for leg q (robot r) with predicted body position (bx, by) and velocity
 * (bvx, bvy); returns 0, or -1 on a zero division. */
static int leg_step(rhex_batch *b, const rhex_robot *p, int64_t q, int64_t r,
                    const double *foot, double bx, double by, double bvx, double bvy,
                    double ref_a, double ref_s, leg_out *o, double *energy, double *min_fy) {
    const double dt = b->dt, mu = p->mu, m_dt = p->m_dt, mg = p->mg, kd = p->kd, ts = p->ts;
    const double wnl = p->wnl;
    double avx = foot[2], avy = foot[3];
    double ax = foot[0] + avx * dt; /* predicted positions (pymunk's position update) */
    double ay = foot[1] + avy * dt;
    double h = b->h[q];
    o->landed = 0;
    o->slip = 0;
    if (ay < h && !b->inc[q]) { /* touchdown, located within the substep */
        b->inc[q] = 1;
        double frac = 0.0;
        if (avy < 0.0) DIV(frac, ay - h, avy * dt);
        if (frac > 1.0) frac = 1.0;
        double hxn = ax - frac * avx * dt;
        b->hx[q] = hxn;
        avx = avx - frac * avx;
        o->landed = 1;
        o->vx = avx;
        ax = hxn;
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
    /* dynamics.hip_kinematics */
    double rx = ax - bx, ry = ay - by, wx = avx - bvx, wy = avy - bvy;
    double length = sqrt(rx * rx + ry * ry);
    double ux, uy, speed, ft, wn, uvn;
    DIV(ux, rx, length);
    DIV(uy, ry, length);
    double e = atan2(-rx, -ry);
    DIV(speed, uy * wx - ux * wy, length);
    e = e - ref_a;
    if (e >= PI) e -= TWO_PI;
    else if (e < -PI) e += TWO_PI;
    const double derr = speed - ref_s;
    const double fs = p->nk * (length - p->l0);
    const double uvb = ux * bvx + uy * bvy;
    double t, hi, pw, f0x, f0y, fd;
    if (ay >= h) { /* swing (or lifted inside its footprint) */
        b->inc[q] = 0;
        b->sl[q] = 0;
        b->yd[q] = 0;
        if (ay > b->clearance) {
            b->sw[q] = 1;
            h = b->h[q] = 0.0;
        }
        /* motor.swing_torque: implicit PD and back-EMF on the new hip speed */
        const double inertia_dt = m_dt * length * length;
        const double base = inertia_dt * speed + mg * ux * length;
        const double pd0 = p->nkp * e + kd * ref_s;
        DIV(wn, base + pd0, inertia_dt + kd);
        t = pd0 - kd * wn;
        hi = ts - ts * wn / wnl;
        if (t > hi) {
            DIV(wn, base + ts, inertia_dt + p->ts_wnl);
            t = ts - ts * wn / wnl;
        } else if (t < hi - p->ts2) {
            DIV(wn, base - ts, inertia_dt + p->ts_wnl);
            t = -ts - ts * wn / wnl;
        }
        pw = t * speed + t * t * p->rloss; /* motor.electrical_power */
        DIV(ft, t, length);
        f0x = fs * ux + ft * uy;
        f0y = fs * uy - ft * ux;
        DIV(uvn, ux * avx + uy * avy + (ux * f0x + uy * f0y) / m_dt - p->dtg * uy
                 + p->a * uvb, p->a1);
        fd = -mu * (uvn - uvb);
        o->lx = f0x + fd * ux;
        o->ly = f0y + fd * uy;
        o->gx = 0.0;
        o->gy = 0.0;
        if (ay < 0.0 && avy > 0.0) o->gy = -b->vis[q] * avy; /* suction out of mud */
    } else {
        /* stance: motor.hip_torque, PD on the measured speed clipped to the envelope */
        hi = ts - ts * speed / wnl;
        const double lo = hi - p->ts2;
        t = p->nkp * e - kd * derr;
        if (t > hi) t = hi;
        else if (t < lo) t = lo;
        pw = t * speed + t * t * p->rloss;
        DIV(ft, t, length);
        f0x = fs * ux + ft * uy;
        f0y = fs * uy - ft * ux;
        if (b->sl[q]) b->hx[q] = ax; /* re-stick where the foot is */
        double kg = b->kg[q], mug = b->mug[q];
        const double muc = b->muc[q];
        double vxn, vyn, fy;
        DIV(vxn, b->hx[q] - ax, dt);
        const double rest = m_dt * avy - mg + f0y + mu * uy * uvb;
        double spring = -kg * (ay - h);
        DIV(vyn, rest - mu * uy * ux * vxn + spring, m_dt + mu * uy * uy + mug);
        fy = spring - mug * vyn;
        if (fy < 0.0) { /* the ground never pulls */
            kg = mug = spring = fy = 0.0;
            DIV(vyn, rest - mu * uy * ux * vxn, m_dt + mu * uy * uy);
        }
        b->yd[q] = 0;
        if (fy > b->fb[q] - b->kh[q] * h) { /* penetrable ground yields */
            b->yd[q] = 1;
            double hn;
            DIV(hn, b->fb[q] + b->kg[q] * ay, b->kg[q] + b->kh[q]);
            if (hn < h) h = b->h[q] = hn;
            spring = b->fb[q] - b->kh[q] * h;
            mug = b->vis[q];
            DIV(vyn, rest - mu * uy * ux * vxn + spring, m_dt + mu * uy * uy + mug);
            fy = spring - mug * vyn;
        }
        fd = -mu * (ux * vxn + uy * vyn - uvb);
        double l_x = f0x + fd * ux, l_y = f0y + fd * uy;
        double fx = m_dt * (vxn - avx) - l_x;
        b->sl[q] = 0;
        const double hold = muc * fy - b->kx[q] * h; /* mu_c F_y + k_x d */
        if (muc < INFINITY && fabs(fx) > hold) { /* slide at the hold limit */
            b->sl[q] = 1;
            o->slip = 1;
            fx = copysign(hold, fx);
            const double cx = b->vis[q]; /* viscous drag of the sliding foot (implicit) */
            const double a00 = m_dt + mu * ux * ux + cx;
            const double a01 = mu * ux * uy;
            const double a11 = m_dt + mu * uy * uy + mug;
            const double b0 = m_dt * avx + f0x + mu * ux * uvb + fx;
            const double b1 = rest + spring;
            const double det = a00 * a11 - a01 * a01;
            DIV(vxn, b0 * a11 - a01 * b1, det);
            DIV(vyn, a00 * b1 - a01 * b0, det);
            fx = fx - cx * vxn;
            fy = spring - mug * vyn;
            if (fy < 0.0) fy = 0.0;
            fd = -mu * (ux * vxn + uy * vyn - uvb);
            l_x = f0x + fd * ux;
            l_y = f0y + fd * uy;
            b->hx[q] = ax;
        }
        o->lx = l_x;
        o->ly = l_y;
        o->gx = fx;
        o->gy = fy;
        if (ay < *min_fy) *min_fy = ay;
    }
    if (pw > 0.0) *energy += pw;
    o->e = e;
    o->tau = t;
    return 0;
}

/* Track.penetrable_near(x, belly_half_length) on robot r's track. */
static int belly_on_soil(const rhex_batch *b, int64_t r, double x) {
    const double *lo = b->belly_lo + r * b->n_seg, *hi = b->belly_hi + r * b->n_seg;
    for (int64_t s = 0; s < b->n_seg; s++)
        if (lo[s] < x && x < hi[s]) return 1;
    return 0;
}

/* Robot r's stride ends at substep i: its state saved, its forces zeroed; it leaves the
 * active set (it goes on falling freely until StrideSim puts it back, through pymunk's API,
 * which also updates the body's transform: its position as pymunk reads it). */
static void end_stride(rhex_batch *b, int64_t r, int64_t i) {
    const int64_t n = b->n;
    b->n_done[r] = i;
    for (int64_t k = 0; k < 3; k++) {
        double *src = b->body[k * n + r];
        double *dst = b->saved + (k * n + r) * 4;
        for (int c = 0; c < 4; c++) dst[c] = src[c];
        src[4] = src[5] = 0.0;
    }
    b->active[r] = 0;
    b->n_active -= 1;
}

/* Robot r's substep i: its forces written into its bodies, or the end of its stride. */
static void robot_substep(rhex_batch *b, int64_t r, int64_t i) {
    const int64_t n = b->n, g = b->n_gaits;
    const rhex_robot *p = b->robot + r;
    const double dt = b->dt;
    double *body = b->body[r], *foot1 = b->body[n + r], *foot2 = b->body[2 * n + r];
    const double bvx = body[2], bvy = body[3];
    const double bx = body[0] + bvx * dt, by = body[1] + bvy * dt;
    if (i == b->n_sub[r]) { /* the stride ends */
        end_stride(b, r, i);
        return;
    }
    if (by < b->fall_height) { /* the robot fell */
        b->fell[r] = 1;
        end_stride(b, r, i);
        return;
    }
    const int64_t col = (i * 2) * g + b->gidx[r];
    double energy = b->energy[r], min_fy = b->min_fy[r];
    leg_out o1, o2;
    if (leg_step(b, p, r, r, foot1, bx, by, bvx, bvy, b->ref_a[col], b->ref_s[col], &o1,
                 &energy, &min_fy) ||
        leg_step(b, p, n + r, r, foot2, bx, by, bvx, bvy, b->ref_a[col + g],
                 b->ref_s[col + g], &o2, &energy, &min_fy)) {
        b->diverged[r] = 1; /* ZeroDivisionError in the reference */
        end_stride(b, r, i);
        return;
    }
    b->energy[r] = energy;
    b->min_fy[r] = min_fy;
    if (o1.landed) foot1[2] = o1.vx;
    if (o2.landed) foot2[2] = o2.vx;
    if (o1.slip || o2.slip) b->slips[r] += 1;
    double fbx = -o1.lx + -o2.lx, fby = -o1.ly + -o2.ly;
    if (by < p->belly && belly_on_soil(b, r, bx)) { /* dynamics.belly_force */
        const double pen = p->kb * (p->belly - by) - p->cb * bvy;
        if (pen > 0.0) {
            b->bellies[r] += 1;
            const double stop = p->mb_dt * fabs(bvx);
            double drag = p->mub * pen;
            if (drag > stop) drag = stop;
            fbx = fbx + -copysign(drag, bvx);
            fby = fby + pen;
        }
    }
    body[4] = fbx;
    body[5] = fby;
    foot1[4] = o1.lx + o1.gx;
    foot1[5] = o1.ly + o1.gy;
    foot2[4] = o2.lx + o2.gx;
    foot2[5] = o2.ly + o2.gy;
    if ((i + 1) % b->every == 0) {
        double *row = b->samples + ((i + 1) / b->every - 1) * 4 * n + r;
        row[0] = o1.e;
        row[n] = o2.e;
        row[2 * n] = o1.tau;
        row[3 * n] = o2.tau;
    }
}

/* Substeps i0 <= i < i1 of the stride: every active robot's forces, then one step of the
 * Space. Returns the substep at which it stopped: i1, or the substep at which the last robot's
 * stride ended (the robots that ended earlier are then still to be put back). */
int64_t rhex_run(rhex_batch *b, int64_t i0, int64_t i1) {
    const int64_t n = b->n;
    for (int64_t i = i0; i < i1; i++) {
        for (int64_t r = 0; r < n; r++)
            if (b->active[r]) robot_substep(b, r, i);
        if (b->n_active == 0) return i;
        b->space_step(b->space, b->dt);
    }
    return i1;
}

/* (x, y, vx, vy) of the 3N bodies into out (3N, 4), as Chipmunk holds them now. */
void rhex_read_state(const rhex_batch *b, double *out) {
    for (int64_t k = 0; k < 3 * b->n; k++)
        for (int c = 0; c < 4; c++) out[4 * k + c] = b->body[k][c];
}

/* The proprioceptive observation of robots cols[0..g_n) (each in [0, n), else -1 and nothing
 * read or written; 0 when done), which played one gait for
 * its whole stride of m trace samples, as env.proprio_observation, sim.stride_trace and
 * BipedSim.poincare_sample compute it in numpy, operation for operation: the hip angle at
 * sample k is the clock's sample_ref[k] plus the error (start_errors at k = 0, then samples),
 * speeds are differences over period, and the sums of squares run in sample order (as numpy's
 * einsum over the samples). samples (M, 4, n), M >= m; start_errors (2, n); sample_ref
 * (m + 1, 2). Out: rms (g_n, 6), the RMS of each leg's angle error [rad], speed error [rad/s]
 * and torque [N m]; poincare (g_n, 4), the errors at the reset ending the stride; unless NULL,
 * the trace's hip angles angle_out (m + 1, 2, g_n) [rad] and speeds speed_out (m, 2, g_n), and
 * the clock's speed at the samples ref_speed_out (m, 2) [rad/s] (sim.stride_trace's ref_speed). */
int64_t rhex_stride_obs(const double *samples, int64_t n, int64_t m, const int64_t *cols,
                        int64_t g_n, const double *start_errors, const double *sample_ref,
                        double period, double *rms, double *poincare, double *angle_out,
                        double *speed_out, double *ref_speed_out) {
    for (int64_t g = 0; g < g_n; g++)
        if (cols[g] < 0 || cols[g] >= n) return -1; /* a robot outside the arrays: nothing read */
    for (int64_t g = 0; g < g_n; g++) {
        const int64_t c = cols[g];
        double angle[2], speed[2] = {0.0, 0.0}, ref_speed[2] = {0.0, 0.0};
        double sum[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int j = 0; j < 2; j++) {
            angle[j] = sample_ref[j] + start_errors[j * n + c];
            if (angle_out) angle_out[j * g_n + g] = angle[j];
        }
        for (int64_t k = 0; k < m; k++) {
            for (int j = 0; j < 2; j++) {
                const double ref = sample_ref[2 * k + j], ref_next = sample_ref[2 * k + 2 + j];
                const double next = ref_next + samples[(4 * k + j) * n + c];
                const double torque = samples[(4 * k + 2 + j) * n + c];
                speed[j] = (next - angle[j]) / period;
                ref_speed[j] = (ref_next - ref) / period;
                const double e_angle = angle[j] - ref, e_speed = speed[j] - ref_speed[j];
                sum[j] = sum[j] + e_angle * e_angle;
                sum[2 + j] = sum[2 + j] + e_speed * e_speed;
                sum[4 + j] = sum[4 + j] + torque * torque;
                angle[j] = next;
                if (angle_out) angle_out[(2 * k + 2 + j) * g_n + g] = next;
                if (speed_out) speed_out[(2 * k + j) * g_n + g] = speed[j];
                if (ref_speed_out && g == 0) ref_speed_out[2 * k + j] = ref_speed[j];
            }
        }
        for (int j = 0; j < 6; j++) rms[6 * g + j] = sqrt(sum[j] / (double)m);
        for (int j = 0; j < 2; j++) {
            const double end_ref = sample_ref[2 * (m - 1) + j] + ref_speed[j] * period;
            poincare[4 * g + j] = angle[j] - end_ref;
            poincare[4 * g + 2 + j] = speed[j] - ref_speed[j];
        }
    }
    return 0;
}
