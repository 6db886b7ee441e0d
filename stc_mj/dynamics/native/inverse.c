/* Native kernel of stc_mj.dynamics.inverse: MuJoCo inverse-dynamics residuals, their Jacobian blocks and
 * their finite-difference Hessian blocks over many points, split across POSIX threads.
 *
 * Every function here repeats, point by point, the MuJoCo calls and floating-point operations of
 * the Python reference (residuals, residual_jacobian_blocks, residual_hessian_blocks in
 * stc_mj/residual.py), so both give the same numbers; see that module for the mathematics.
 *
 * Layouts (all doubles, C order of the numpy arrays stc_mj/native.py passes):
 *   z       npts vectors of nz = nq + 2 nv + nu values z_p = [q; v; a; ctrl], point after point,
 *           i.e. the (nz, npts) array in column-major (Fortran) order. Units: m or rad, m/s or
 *           rad/s, m/s^2 or rad/s^2, ctrl in the actuators' units.
 *   r       (npts, nv): r[p, j] = qfrc_inverse_j - qfrc_actuator_j at point p (N or N.m).
 *   blocks  (npts, nz, nv): blocks[p, i, j] = d r_j / d z_i, MuJoCo's transposed layout.
 *   hess    (npts, nz, nv, nz): hess[p, i, j, k] = d^2 r_j / dz_i dz_k.
 * The model must have nq == nv (no quaternion joints), as the Python reference assumes; the
 * caller checks this and MuJoCo's own preconditions of mjd_inverseFD (no RK4, no noslip, no
 * sleeping), since an mju_error raised on a worker thread cannot reach Python.
 *
 * Each worker thread owns one mjData and a contiguous range of points; the calling thread works
 * on the first range itself. The model is only read.
 */

#include <mujoco/mujoco.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

_Static_assert(sizeof(mjtNum) == sizeof(double), "MuJoCo must be built with double mjtNum");

/* One worker's MuJoCo data and scratch vectors. */
typedef struct {
  mjData* d;
  double* zp;      /* perturbed point, nz */
  double* jplus;   /* Jacobian block at z + h e_k, nz * nv */
  double* jminus;  /* Jacobian block at z - h e_k, nz * nv */
  double* f0;      /* actuator force at zero ctrl, nv */
} Worker;

/* Per-model handle: created once, freed by stc_destroy. */
typedef struct {
  const mjModel* m;
  int nthread;
  Worker* workers;
} Handle;

/* What one thread computes: a kind of output over points [lo, hi). */
typedef enum { RESIDUALS, JACOBIAN, HESSIAN } Kind;

typedef struct {
  const mjModel* m;
  Worker* w;
  Kind kind;
  const double* z;
  int lo, hi;
  double eps;         /* mjd_inverseFD forward-difference step */
  double hstep;       /* relative central-difference step of the Hessian */
  const int* vary;    /* probed variables of the Hessian, nvary indices into z[:nq + nv] */
  int nvary;
  const char* probed; /* probed[i] = 1 if i is in vary, nz flags */
  int skip_dfda_v;    /* velocity probes: skip d/da (the mass matrix does not depend on v) */
  int mixed_from_q;   /* velocity probes: v and ctrl rows only, q rows by symmetry */
  double* out;
} Task;

static int nz_of(const mjModel* m) { return m->nq + 2 * m->nv + m->nu; }

/* qpos, qvel, qacc, ctrl of d from zp = [q; v; a; ctrl]. */
static void set_state(const mjModel* m, mjData* d, const double* zp) {
  int nq = m->nq, nv = m->nv;
  memcpy(d->qpos, zp, sizeof(double) * nq);
  memcpy(d->qvel, zp + nq, sizeof(double) * nv);
  memcpy(d->qacc, zp + nq + nv, sizeof(double) * nv);
  memcpy(d->ctrl, zp + nq + 2 * nv, sizeof(double) * m->nu);
}

/* r = qfrc_inverse - qfrc_actuator at zp (nv values, N or N.m). */
static void residual_point(const mjModel* m, mjData* d, const double* zp, double* r) {
  set_state(m, d, zp);
  mj_inverse(m, d);
  memcpy(r, d->qfrc_inverse, sizeof(double) * m->nv);
  mj_fwdActuation(m, d); /* mj_inverse leaves qfrc_actuator stale */
  for (int j = 0; j < m->nv; j++) r[j] -= d->qfrc_actuator[j];
}

/* block (nz, nv) = d r / d z at zp, transposed; with_dfdq / with_dfda = 0 leave the q / a rows
 * zero (mjd_inverseFD then skips those perturbations). */
static void jacobian_point(const mjModel* m, Worker* w, const double* zp, double eps,
                           int with_dfdq, int with_dfda, double* block) {
  int nq = m->nq, nv = m->nv, nu = m->nu;
  mjData* d = w->d;
  double* dfda = block + (nq + nv) * nv;
  set_state(m, d, zp);
  if (!with_dfdq) memset(block, 0, sizeof(double) * nq * nv);
  if (!with_dfda) memset(dfda, 0, sizeof(double) * nv * nv);
  mjd_inverseFD(m, d, eps, 1, with_dfdq ? block : NULL, block + nq * nv, with_dfda ? dfda : NULL,
                NULL, NULL, NULL, NULL);
  /* Actuator force is affine in ctrl: d qfrc_actuator / d ctrl_j = f(e_j) - f(0). */
  mj_inverse(m, d); /* refresh actuator lengths and moments (mjd_inverseFD left them perturbed) */
  memset(d->ctrl, 0, sizeof(double) * nu);
  mj_fwdActuation(m, d);
  memcpy(w->f0, d->qfrc_actuator, sizeof(double) * nv);
  for (int j = 0; j < nu; j++) {
    double* row = block + (nq + 2 * nv + j) * nv;
    memset(d->ctrl, 0, sizeof(double) * nu);
    d->ctrl[j] = 1.0;
    mj_fwdActuation(m, d);
    for (int i = 0; i < nv; i++) row[i] = -(d->qfrc_actuator[i] - w->f0[i]);
  }
}

/* hess (nz, nv, nz) at zp: central differences of the Jacobian block over t->vary, then the
 * rows of the other variables by symmetry (r is linear in them). A velocity probe differences
 * only the v, ctrl rows: its q rows, d2r/dq dv, are the q probes' v rows by symmetry (and zero
 * for an unprobed q, on which the Jacobian does not depend), its a rows zero (M(q)); this
 * skips mjd_inverseFD's position and acceleration perturbations there. */
static void hessian_point(const Task* t, const double* zp, double* hess) {
  const mjModel* m = t->m;
  Worker* w = t->w;
  int nq = m->nq, nv = m->nv, nz = nz_of(m), nb = nz * nv;
  memset(hess, 0, sizeof(double) * nb * nz);
  memcpy(w->zp, zp, sizeof(double) * nz);
  for (int n = 0; n < t->nvary; n++) {
    int k = t->vary[n];
    int velocity = k >= nq && k < nq + nv;
    int with_dfda = !(velocity && (t->skip_dfda_v || t->mixed_from_q));
    int with_dfdq = !(velocity && t->mixed_from_q);
    double mag = zp[k] < 0 ? -zp[k] : zp[k];
    if (mag < 1.0) mag = 1.0; /* numpy.maximum(1, |z_k|); NaN stays NaN */
    double h = t->hstep * mag;
    w->zp[k] = zp[k] + h;
    jacobian_point(m, w, w->zp, t->eps, with_dfdq, with_dfda, w->jplus);
    w->zp[k] = zp[k] - h;
    jacobian_point(m, w, w->zp, t->eps, with_dfdq, with_dfda, w->jminus);
    w->zp[k] = zp[k];
    double twoh = 2 * h;
    for (int ij = 0; ij < nb; ij++) hess[ij * nz + k] = (w->jplus[ij] - w->jminus[ij]) / twoh;
  }
  if (t->mixed_from_q) { /* hess[q_i, j, v_k] = hess[v_k, j, q_i] for probed q_i and v_k */
    for (int n = 0; n < t->nvary; n++) {
      int k = t->vary[n];
      if (k < nq) continue;
      for (int i = 0; i < nq; i++) {
        if (!t->probed[i]) continue;
        for (int j = 0; j < nv; j++) hess[(i * nv + j) * nz + k] = hess[(k * nv + j) * nz + i];
      }
    }
  }
  /* hess[i, j, l] = hess[l, j, i] for i probed and l not probed. */
  for (int n = 0; n < t->nvary; n++) {
    int i = t->vary[n];
    for (int l = 0; l < nz; l++) {
      if (t->probed[l]) continue;
      for (int j = 0; j < nv; j++) hess[(i * nv + j) * nz + l] = hess[(l * nv + j) * nz + i];
    }
  }
}

static void* run(void* arg) {
  const Task* t = arg;
  const mjModel* m = t->m;
  int nv = m->nv, nz = nz_of(m);
  for (int p = t->lo; p < t->hi; p++) {
    const double* zp = t->z + (size_t)p * nz;
    if (t->kind == RESIDUALS) {
      residual_point(m, t->w->d, zp, t->out + (size_t)p * nv);
    } else if (t->kind == JACOBIAN) {
      jacobian_point(m, t->w, zp, t->eps, 1, 1, t->out + (size_t)p * nz * nv);
    } else {
      hessian_point(t, zp, t->out + (size_t)p * nz * nv * nz);
    }
  }
  return NULL;
}

/* Fewest points worth a thread of their own. A second thread costs ~70 us per call (measured on
 * a 2-CPU VM: mostly waking the idle CPU); a residual takes ~1.5 us a point, a Jacobian block
 * ~15 us, a Hessian block ~170 us (lamp, 5 dofs). The split does not change any result. */
static int min_points(Kind kind) { return kind == RESIDUALS ? 256 : kind == JACOBIAN ? 8 : 1; }

/* Split [0, npts) into up to h->nthread contiguous ranges; the caller runs the first one. A
 * thread that cannot be started has its range run by the caller instead. */
static void run_all(const Handle* h, Task task, int npts) {
  int nt = npts / min_points(task.kind);
  if (nt > h->nthread) nt = h->nthread;
  if (nt < 1) nt = 1;
  if (npts < 1) return;
  Task tasks[nt];
  pthread_t ids[nt];
  int started[nt];
  for (int i = 0; i < nt; i++) {
    tasks[i] = task;
    tasks[i].w = &h->workers[i];
    tasks[i].lo = (int)((long long)npts * i / nt);
    tasks[i].hi = (int)((long long)npts * (i + 1) / nt);
    started[i] = i > 0 && pthread_create(&ids[i], NULL, run, &tasks[i]) == 0;
  }
  run(&tasks[0]);
  for (int i = 1; i < nt; i++) {
    if (started[i]) {
      pthread_join(ids[i], NULL);
    } else {
      run(&tasks[i]);
    }
  }
}

static void free_workers(Worker* ws, int n) {
  for (int i = 0; i < n; i++) {
    if (ws[i].d) mj_deleteData(ws[i].d);
    free(ws[i].zp);
    free(ws[i].jplus);
    free(ws[i].jminus);
    free(ws[i].f0);
  }
  free(ws);
}

/* A handle with nthread workers for model m (NULL if out of memory or nq != nv). */
Handle* stc_create(const mjModel* m, int nthread) {
  if (!m || nthread < 1 || m->nq != m->nv) return NULL;
  Handle* h = calloc(1, sizeof(Handle));
  Worker* ws = calloc(nthread, sizeof(Worker));
  if (!h || !ws) {
    free(h);
    free(ws);
    return NULL;
  }
  int nz = nz_of(m), nv = m->nv;
  for (int i = 0; i < nthread; i++) {
    ws[i].d = mj_makeData(m);
    ws[i].zp = malloc(sizeof(double) * (nz + 1));
    ws[i].jplus = malloc(sizeof(double) * (nz * nv + 1));
    ws[i].jminus = malloc(sizeof(double) * (nz * nv + 1));
    ws[i].f0 = malloc(sizeof(double) * (nv + 1));
    if (!ws[i].d || !ws[i].zp || !ws[i].jplus || !ws[i].jminus || !ws[i].f0) {
      free_workers(ws, i + 1);
      free(h);
      return NULL;
    }
  }
  h->m = m;
  h->nthread = nthread;
  h->workers = ws;
  return h;
}

void stc_destroy(Handle* h) {
  if (!h) return;
  free_workers(h->workers, h->nthread);
  free(h);
}

/* r (npts, nv) at z (npts, nz). Returns 0. */
int stc_residuals(const Handle* h, const double* z, int npts, double* r) {
  Task t = {.m = h->m, .kind = RESIDUALS, .z = z, .out = r};
  run_all(h, t, npts);
  return 0;
}

/* blocks (npts, nz, nv) at z (npts, nz), mjd_inverseFD step eps. Returns 0. */
int stc_jacobian_blocks(const Handle* h, const double* z, int npts, double eps, double* blocks) {
  Task t = {.m = h->m, .kind = JACOBIAN, .z = z, .eps = eps, .out = blocks};
  run_all(h, t, npts);
  return 0;
}

/* hess (npts, nz, nv, nz) at z (npts, nz): steps hstep * max(1, |z_k|) for k in vary (nvary
 * distinct indices in [0, nq + nv)). Returns 0, or -1 if vary is invalid. */
int stc_hessian_blocks(const Handle* h, const double* z, int npts, const int* vary, int nvary,
                       double eps, double hstep, int skip_dfda_v, int mixed_from_q,
                       double* hess) {
  const mjModel* m = h->m;
  int nz = nz_of(m);
  char probed[nz > 0 ? nz : 1];
  memset(probed, 0, sizeof(probed));
  for (int n = 0; n < nvary; n++) {
    int k = vary[n];
    if (k < 0 || k >= m->nq + m->nv || probed[k]) return -1;
    probed[k] = 1;
  }
  Task t = {.m = m, .kind = HESSIAN, .z = z, .eps = eps, .hstep = hstep, .vary = vary,
            .nvary = nvary, .probed = probed, .skip_dfda_v = skip_dfda_v,
            .mixed_from_q = mixed_from_q, .out = hess};
  run_all(h, t, npts);
  return 0;
}
