/* The generated C API's instances, from C: two instances in caller-provided
 * memory, run interleaved with the static one, give bit for bit what each
 * sequence gives alone on the static instance (so they share no state), and
 * memory that is short, misaligned or NULL is refused. L-NMPC (a controller)
 * and NMHE (the estimator): the two kinds of generated C API. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "l_nmpc_solver.h"
#include "nmhe_solver.h"

static int failures = 0;

#define CHECK(cond)                                                  \
  do {                                                               \
    if (!(cond)) {                                                   \
      fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
      ++failures;                                                    \
    }                                                                \
  } while (0)

/* A call on `solver`, or on the static instance where it is NULL. */
#define L_CALL(solver, fn, ...) ((solver) ? l_nmpc_solver_##fn((solver), __VA_ARGS__) : l_nmpc_##fn(__VA_ARGS__))
#define L_CALL0(solver, fn) ((solver) ? l_nmpc_solver_##fn(solver) : l_nmpc_##fn())

enum { kSteps = 15 };

/* One L-NMPC run from a tilted state, advanced one RTI step at a time so that
 * runs on several instances can be interleaved. `tilt` tells two runs apart. */
typedef struct {
  l_nmpc_solver* solver; /* NULL: the static instance */
  double x[L_NMPC_NX];
  double u[kSteps][L_NMPC_NU];
  int status[kSteps];
  double objective;
} LowLevelRun;

static void low_level_begin(LowLevelRun* r, l_nmpc_solver* solver, double tilt) {
  const double od[L_NMPC_NOD] = {593.8, 603.4, 544.4, 0, 0};
  const double p[L_NMPC_NP] = {6.85e-6, 3.35e-7};
  const double y[L_NMPC_NY] = {tilt, -0.1, 0.05, 0, 0, 0, 595, 605, 544, 0.173};
  const double yN[L_NMPC_NYN] = {tilt, -0.1, 0.05, 0, 0, 0};
  memset(r, 0, sizeof *r);
  r->solver = solver;
  r->x[0] = 0.05;
  r->x[1] = 0.02;
  r->x[3] = 0.1 + tilt;
  CHECK(L_CALL0(solver, init) == NMPC_SUCCESS);
  CHECK(L_CALL(solver, set_online_data, -1, od) == NMPC_SUCCESS);
  CHECK(L_CALL(solver, set_parameters, p) == NMPC_SUCCESS);
  CHECK(L_CALL(solver, set_reference, -1, y) == NMPC_SUCCESS);
  CHECK(L_CALL(solver, set_terminal_reference, yN) == NMPC_SUCCESS);
}

static void low_level_step(LowLevelRun* r, int k) {
  CHECK(L_CALL0(r->solver, preparation) == NMPC_SUCCESS);
  r->status[k] = L_CALL(r->solver, feedback, r->x, r->u[k]);
  if (r->solver) l_nmpc_solver_shift(r->solver);
  else l_nmpc_shift();
  r->x[3] *= 0.9; /* a made-up measurement sequence */
  r->x[0] += 0.001;
  r->objective = r->solver ? l_nmpc_solver_get_objective(r->solver) : l_nmpc_get_objective();
}

static void low_level_alone(LowLevelRun* r, double tilt) {
  low_level_begin(r, NULL, tilt);
  for (int k = 0; k < kSteps; ++k) low_level_step(r, k);
}

static int same_run(const LowLevelRun* a, const LowLevelRun* b) {
  return memcmp(a->u, b->u, sizeof a->u) == 0 && memcmp(a->status, b->status, sizeof a->status) == 0 &&
         memcmp(&a->objective, &b->objective, sizeof a->objective) == 0;
}

/* Memory for one instance of `size` bytes aligned to `align` (the heap is the
 * test's: the API itself never allocates). */
static void* instance_memory(size_t size, size_t align) {
  return aligned_alloc(align, (size + align - 1) / align * align);
}

static void controller_instances(void) {
  const size_t size = l_nmpc_sizeof(), align = l_nmpc_alignof();
  CHECK(size > 0);
  CHECK(align >= sizeof(double) && (align & (align - 1)) == 0);

  /* Refused: NULL, one byte short, misaligned (one byte past an aligned block). */
  unsigned char* raw = instance_memory(size + align, align);
  CHECK(raw != NULL);
  CHECK(l_nmpc_create(NULL, size) == NULL);
  CHECK(l_nmpc_create(raw, size - 1) == NULL);
  CHECK(l_nmpc_create(raw + 1, size + align - 1) == NULL);
  free(raw);

  LowLevelRun ref_a, ref_b;
  low_level_alone(&ref_a, 0.2);
  low_level_alone(&ref_b, -0.15);
  CHECK(!same_run(&ref_a, &ref_b)); /* else sharing state could go unnoticed */
  for (int k = 0; k < kSteps; ++k) CHECK(ref_a.status[k] == NMPC_SUCCESS && ref_b.status[k] == NMPC_SUCCESS);

  void* mem_a = instance_memory(size, align);
  void* mem_b = instance_memory(size, align);
  l_nmpc_solver* a = l_nmpc_create(mem_a, size);
  l_nmpc_solver* b = l_nmpc_create(mem_b, size);
  CHECK(a != NULL && (void*)a == mem_a);
  CHECK(b != NULL && (void*)b == mem_b);
  if (a == NULL || b == NULL) return;
  /* A new instance is at the defaults, as after init (status, iterate). */
  CHECK(l_nmpc_solver_get_status(a) == NMPC_SUCCESS);
  double x[L_NMPC_NX] = {0}, u[L_NMPC_NU];
  CHECK(l_nmpc_solver_feedback(a, x, u) == NMPC_NOT_PREPARED);

  LowLevelRun run_a, run_b, run_static;
  low_level_begin(&run_a, a, 0.2);
  low_level_begin(&run_b, b, -0.15);
  low_level_begin(&run_static, NULL, 0.2);
  for (int k = 0; k < kSteps; ++k) {
    low_level_step(&run_a, k);
    low_level_step(&run_b, k);
    low_level_step(&run_static, k);
  }
  CHECK(same_run(&run_a, &ref_a));
  CHECK(same_run(&run_b, &ref_b));
  CHECK(same_run(&run_static, &ref_a));
  CHECK(l_nmpc_solver_get_state(a, L_NMPC_N + 1, x) == NMPC_INVALID_INPUT);
  /* A rejected feedback (no x0) is the status, not the earlier success. */
  CHECK(l_nmpc_solver_preparation(a) == NMPC_SUCCESS);
  CHECK(l_nmpc_solver_feedback(a, NULL, u) == NMPC_INVALID_INPUT);
  CHECK(l_nmpc_solver_get_status(a) == NMPC_INVALID_INPUT);
  CHECK(l_nmpc_solver_get_status(b) == NMPC_SUCCESS);

  l_nmpc_destroy(a);
  l_nmpc_destroy(b);
  l_nmpc_destroy(NULL);
  free(mem_a);
  free(mem_b);
}

/* One NMHE sample on `solver` (NULL: static): its status and newest state. */
static int estimator_sample(nmhe_solver* solver, double scale, double x_si[NMHE_NX]) {
  double z[NMHE_NY] = {0};
  z[2] = -1.0 * scale;
  z[12] = 593.8;
  z[13] = 603.4;
  z[14] = 544.4;
  z[15] = 0.173 * scale;
  if (solver) {
    CHECK(nmhe_solver_push_measurement(solver, z) == NMPC_SUCCESS);
    CHECK(nmhe_solver_preparation(solver) == NMPC_SUCCESS);
    return nmhe_solver_feedback(solver, x_si);
  }
  CHECK(nmhe_push_measurement(z) == NMPC_SUCCESS);
  CHECK(nmhe_preparation() == NMPC_SUCCESS);
  return nmhe_feedback(x_si);
}

static void estimator_instances(void) {
  const size_t size = nmhe_sizeof(), align = nmhe_alignof();
  unsigned char* raw = instance_memory(size + align, align);
  CHECK(nmhe_create(raw, size - 1) == NULL);
  CHECK(nmhe_create(raw + 1, size + align - 1) == NULL);
  free(raw);

  double ref_a[5][NMHE_NX], ref_b[5][NMHE_NX];
  int ref_status[2][5];
  CHECK(nmhe_init() == NMPC_SUCCESS);
  for (int k = 0; k < 5; ++k) ref_status[0][k] = estimator_sample(NULL, 1.0, ref_a[k]);
  CHECK(nmhe_init() == NMPC_SUCCESS);
  for (int k = 0; k < 5; ++k) ref_status[1][k] = estimator_sample(NULL, 2.0, ref_b[k]);
  CHECK(memcmp(ref_a, ref_b, sizeof ref_a) != 0);

  void* mem_a = instance_memory(size, align);
  void* mem_b = instance_memory(size, align);
  nmhe_solver* a = nmhe_create(mem_a, size);
  nmhe_solver* b = nmhe_create(mem_b, size);
  CHECK(a != NULL && b != NULL);
  if (a == NULL || b == NULL) return;
  CHECK(nmhe_init() == NMPC_SUCCESS);
  for (int k = 0; k < 5; ++k) {
    double xa[NMHE_NX], xb[NMHE_NX], xs[NMHE_NX];
    CHECK(estimator_sample(a, 1.0, xa) == ref_status[0][k]);
    CHECK(estimator_sample(b, 2.0, xb) == ref_status[1][k]);
    CHECK(estimator_sample(NULL, 1.0, xs) == ref_status[0][k]);
    CHECK(ref_status[0][k] == NMPC_SUCCESS || ref_status[0][k] == NMPC_QP_MAX_ITERATIONS);
    CHECK(memcmp(xa, ref_a[k], sizeof xa) == 0);
    CHECK(memcmp(xb, ref_b[k], sizeof xb) == 0);
    CHECK(memcmp(xs, ref_a[k], sizeof xs) == 0);
  }
  CHECK(nmhe_solver_get_window_intervals(a) == nmhe_get_window_intervals());
  /* A rejected feedback (the new node has no measurement) is the status. */
  CHECK(nmhe_solver_preparation(a) == NMPC_SUCCESS);
  CHECK(nmhe_solver_feedback(a, NULL) == NMPC_INVALID_INPUT);
  CHECK(nmhe_solver_get_status(a) == NMPC_INVALID_INPUT);
  nmhe_destroy(a);
  nmhe_destroy(b);
  free(mem_a);
  free(mem_b);
}

int main(void) {
  controller_instances();
  estimator_instances();
  if (failures > 0) {
    fprintf(stderr, "%d checks failed\n", failures);
    return 1;
  }
  printf("C API instances: all checks passed\n");
  return 0;
}
