"""C source of the direct CVODES driver of :mod:`gearhbm.numerics.cvodes_direct` (one string,
so it ships inside the package and its digest is part of the compiled library's cache key)."""

__all__ = ["DRIVER_C"]

DRIVER_C = r"""/* The NI integrator without CasADi's per-callback wrapper (gearhbm.numerics.cvodes_direct).

   The same CVODES (the copy inside CasADi's cvodes plugin, linked here), the same right-hand
   side and Jacobian (CasADi's generated C of the integrator's own daeF and jacF, included
   below), and the same Newton linear algebra as CasADi's CVODES interface: the Jacobian
   projected onto its pattern with the diagonal, scaled by -gamma, 1 added on the diagonal,
   factorised by CasADi's sparse QR at each setup and solved at each Newton iteration. The
   calls into CVODES are those CasADi makes, so the steps and every number are the same; what
   is left out is CasADi's bookkeeping around each callback (two CPU-clock system calls for its
   timing statistics, a Python interrupt check, memory checkout, the virtual machine of the
   SX function), about three quarters of the time of a fig02 NI point. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <malloc.h>

#include "ni_gen.c"

typedef double realtype;
typedef struct generic_nvector *N_Vector;
typedef int (*rhs_fn)(realtype, N_Vector, N_Vector, void *);
typedef void (*err_fn)(int, const char *, const char *, char *, void *);
typedef int (*lsetup_fn)(void *, int, N_Vector, N_Vector, int *, N_Vector, N_Vector, N_Vector);
typedef int (*lsolve_fn)(void *, N_Vector, N_Vector, N_Vector, N_Vector);

/* CVODES 2.x entry points exported by CasADi's plugin */
extern void *CVodeCreate(int lmm, int iter);
extern int CVodeInit(void *mem, rhs_fn f, realtype t0, N_Vector y0);
extern int CVodeSStolerances(void *mem, realtype rtol, realtype atol);
extern int CVodeSetMaxNumSteps(void *mem, long mxsteps);
extern int CVodeSetMaxNonlinIters(void *mem, int maxcor);
extern int CVodeSetMaxErrTestFails(void *mem, int maxnef);
extern int CVodeSetMinStep(void *mem, realtype hmin);
extern int CVodeSetUserData(void *mem, void *data);
extern int CVodeSetErrHandlerFn(void *mem, err_fn f, void *data);
extern int CVodeSetStopTime(void *mem, realtype tstop);
extern int CVode(void *mem, realtype tout, N_Vector yout, realtype *tret, int itask);
extern int CVodeGetCurrentTime(void *mem, realtype *t);
extern int CVodeGetIntegratorStats(void *mem, long *nsteps, long *nfevals, long *nlinsetups,
    long *netfails, int *qlast, int *qcur, realtype *hinused, realtype *hlast, realtype *hcur,
    realtype *tcur);
extern void CVodeFree(void **mem);
extern int CVSpgmr(void *mem, int pretype, int maxl);
extern N_Vector N_VNew_Serial(long n);
extern void N_VDestroy_Serial(N_Vector v);
extern realtype *N_VGetArrayPointer(N_Vector v);

#define CV_NEWTON 2
#define CV_NORMAL 1

/* Where CVODES keeps its linear-solver hooks and gamma, in bytes from the start of its memory
   block; found by gh_probe() on a scratch block. CasADi sets the same fields. */
static long off_lsetup = -1, off_lsolve, off_lmem, off_setup_nonnull, off_gamma;

typedef struct {
  int nx, nnz_jac, nnz_m;
  const double *p;
  const casadi_int *proj, *diag;          /* jac's nonzeros and the diagonal inside M */
  const casadi_int *sp_m, *sp_v, *sp_r, *prinv, *pc;   /* the QR's patterns */
  double *jac, *m, *qv, *qr, *qbeta, *qw, *x;
  casadi_int *iw;
  double *w;
} driver_t;

static driver_t *driver_of(void *cv_mem) { return *(driver_t **)((char *)cv_mem + off_lmem); }

/* Any Inf or NaN among v[0..n)? By the exponent bits: -ffinite-math-only folds isfinite(). */
static int non_finite(const double *v, int n) {
  for (int i = 0; i < n; ++i) {
    unsigned long long u;
    memcpy(&u, v + i, sizeof u);
    if (((u >> 52) & 0x7ff) == 0x7ff) return 1;
  }
  return 0;
}

/* As CasADi: a failed evaluation or a non-finite output is a recoverable error (flag 1), on
   which CVODES retries with a smaller step. */
static int rhs(realtype t, N_Vector x, N_Vector xdot, void *data) {
  driver_t *d = (driver_t *)data;
  const double *arg[5] = {&t, N_VGetArrayPointer(x), 0, d->p, 0};
  double *res[2] = {N_VGetArrayPointer(xdot), 0};
  if (daeF(arg, res, d->iw, d->w, 0)) return 1;
  return non_finite(res[0], d->nx);
}

static int lsetup(void *cv_mem, int convfail, N_Vector x, N_Vector xdot, int *jcur,
                  N_Vector t1, N_Vector t2, N_Vector t3) {
  driver_t *d = driver_of(cv_mem);
  realtype t;
  CVodeGetCurrentTime(cv_mem, &t);
  double gamma = *(double *)((char *)cv_mem + off_gamma);
  const double *arg[5] = {&t, N_VGetArrayPointer(x), 0, d->p, 0};
  double *res[4] = {d->jac, 0, 0, 0};
  if (jacF(arg, res, d->iw, d->w, 0) || non_finite(d->jac, d->nnz_jac)) return 1;
  for (int k = 0; k < d->nnz_m; ++k) d->m[k] = 0;
  for (int k = 0; k < d->nnz_jac; ++k) d->m[d->proj[k]] = d->jac[k];
  for (int k = 0; k < d->nnz_m; ++k) d->m[k] *= -gamma;
  for (int k = 0; k < d->nx; ++k) d->m[d->diag[k]] += 1;
  casadi_qr(d->sp_m, d->m, d->qw, d->sp_v, d->qv, d->sp_r, d->qr, d->qbeta, d->prinv, d->pc);
  *jcur = 1;
  return 0;
}

static int lsolve(void *cv_mem, N_Vector b, N_Vector weight, N_Vector x, N_Vector xdot) {
  driver_t *d = driver_of(cv_mem);
  double *rhs_b = N_VGetArrayPointer(b);
  memcpy(d->x, rhs_b, sizeof(double) * d->nx);
  casadi_qr_solve(d->x, 1, 0, d->sp_v, d->qv, d->sp_r, d->qr, d->qbeta, d->prinv, d->pc, d->qw);
  memcpy(rhs_b, d->x, sizeof(double) * d->nx);
  return 0;
}

/* CVODES's warnings and errors go to stderr, as CasADi prints them */
static void print_message(int code, const char *module, const char *fn, char *msg, void *data) {
  fprintf(stderr, "%s\n", msg);
}
static int zero_rhs(realtype t, N_Vector x, N_Vector xdot, void *data) { return 0; }

/* Attach CVODES's own SPGMR solver to a scratch block: the five words it changes are linit,
   lsetup, lsolve, lfree and lmem, in that order. Gamma and the setup flag sit at fixed
   distances from them in every CVODES 2.x; four setters check those distances. 0 = found. */
int gh_probe(void) {
  if (off_lsetup >= 0) return 0;
  void *mem = CVodeCreate(1, CV_NEWTON);
  N_Vector y = N_VNew_Serial(1);
  if (!mem || !y) return 2;
  N_VGetArrayPointer(y)[0] = 0;
  CVodeInit(mem, zero_rhs, 0.0, y);
  size_t n = malloc_usable_size(mem) / sizeof(unsigned long);
  unsigned long *words = (unsigned long *)mem, *before = malloc(n * sizeof(unsigned long));
  memcpy(before, words, n * sizeof(unsigned long));
  CVSpgmr(mem, 1, 0);
  long changed[8];
  int n_changed = 0, ok = 0;
  for (size_t i = 0; i < n; ++i)
    if (words[i] != before[i] && n_changed++ < 8) changed[n_changed - 1] = (long)i;
  free(before);
  if (n_changed == 5 && changed[4] - changed[0] == 4) {
    long linit = 8 * changed[0], gamma = linit - 392;
    char *b = (char *)mem;
    CVodeSetMaxNumSteps(mem, 123457);
    CVodeSetMaxNonlinIters(mem, 7);
    CVodeSetMaxErrTestFails(mem, 9);
    CVodeSetMinStep(mem, 0.0625);
    if (gamma > 0 && *(long *)(b + gamma + 104) == 123457 && *(int *)(b + gamma + 112) == 7 &&
        *(int *)(b + gamma + 124) == 9 && *(double *)(b + gamma + 136) == 0.0625 &&
        *(int *)(b + linit + 32 + 84) == 0) {
      off_lsetup = linit + 8;
      off_lsolve = linit + 16;
      off_lmem = linit + 32;
      off_setup_nonnull = off_lmem + 84;
      off_gamma = gamma;
      ok = 1;
    }
  }
  CVodeFree(&mem);          /* frees the SPGMR memory too */
  N_VDestroy_Serial(y);
  return ok ? 0 : 1;
}

/* Integrate from x0 at s = 0 to the output times tout[0..n_out) as CasADi's integrator does
   (stop time tout[n_out - 1], CV_NORMAL to each output time, skipped when closer than 1e-9)
   and write the states to xout (n_out x nx). sizes = {nx, nnz_jac, nnz_m, nnz_v, nnz_r, sz_iw,
   sz_w}; patterns = {proj, diag, sp_m, sp_v, sp_r, prinv, pc}. Returns 0 or the CVODES flag
   (< 0); -100 when gh_probe() has not succeeded, -101 when out of memory. */
int gh_integrate(int lmm, const double *x0, const double *p, int n_out, const double *tout,
                 double rtol, double atol, long max_steps, const long long *sizes,
                 const casadi_int *const *patterns, double *xout, long *stats) {
  if (off_lsetup < 0) return -100;
  int nx = (int)sizes[0];
  driver_t d;
  d.nx = nx; d.nnz_jac = (int)sizes[1]; d.nnz_m = (int)sizes[2]; d.p = p;
  d.proj = patterns[0]; d.diag = patterns[1]; d.sp_m = patterns[2]; d.sp_v = patterns[3];
  d.sp_r = patterns[4]; d.prinv = patterns[5]; d.pc = patterns[6];
  long n_work = sizes[1] + sizes[2] + sizes[3] + sizes[4] + 3 * (long)d.sp_v[0] + nx + sizes[6] + 4;
  double *work = malloc(sizeof(double) * n_work);
  d.iw = malloc(sizeof(casadi_int) * (sizes[5] + 1));
  if (!work || !d.iw) { free(work); free(d.iw); return -101; }
  d.jac = work; d.m = d.jac + sizes[1]; d.qv = d.m + sizes[2]; d.qr = d.qv + sizes[3];
  d.qbeta = d.qr + sizes[4]; d.qw = d.qbeta + d.sp_v[0]; d.x = d.qw + 2 * d.sp_v[0];
  d.w = d.x + nx;
  void *mem = CVodeCreate(lmm, CV_NEWTON);
  N_Vector y = N_VNew_Serial(nx);
  int flag = (mem && y) ? 0 : -101;
  if (!flag) {
    memcpy(N_VGetArrayPointer(y), x0, sizeof(double) * nx);
    flag = CVodeInit(mem, rhs, 0.0, y);
  }
  if (flag >= 0) {
    CVodeSetErrHandlerFn(mem, print_message, 0);
    CVodeSetUserData(mem, &d);
    flag = CVodeSStolerances(mem, rtol, atol);
  }
  if (flag >= 0) flag = CVodeSetMaxNumSteps(mem, max_steps);
  if (flag >= 0) {
    char *b = (char *)mem;
    *(void **)(b + off_lmem) = &d;
    *(lsetup_fn *)(b + off_lsetup) = lsetup;
    *(lsolve_fn *)(b + off_lsolve) = lsolve;
    *(int *)(b + off_setup_nonnull) = 1;
  }
  double t = 0.0, tf = tout[n_out - 1];
  for (int k = 0; k < n_out && flag >= 0; ++k) {
    flag = CVodeSetStopTime(mem, tf);
    if (flag >= 0 && (tout[k] - t >= 1e-9 || t - tout[k] >= 1e-9)) {
      double tret = t;
      flag = CVode(mem, tout[k], y, &tret, CV_NORMAL);
    }
    if (flag < 0) break;
    t = tout[k];
    memcpy(xout + (long)k * nx, N_VGetArrayPointer(y), sizeof(double) * nx);
  }
  if (stats && mem) {
    int q1, q2;
    double h1, h2, h3, tc;
    CVodeGetIntegratorStats(mem, stats, stats + 1, stats + 2, stats + 3, &q1, &q2, &h1, &h2, &h3, &tc);
  }
  if (mem) {
    *(void **)((char *)mem + off_lmem) = 0;
    CVodeFree(&mem);
  }
  if (y) N_VDestroy_Serial(y);
  free(work);
  free(d.iw);
  return flag < 0 ? flag : 0;
}
"""
