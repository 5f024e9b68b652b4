/* Status codes returned by the C API of every generated solver; the same values
 * as nmpc::SolverStatus (status.hpp), for C callers. */
#ifndef NMPC_STATUS_H
#define NMPC_STATUS_H

enum nmpc_status {
  NMPC_SUCCESS = 0,            /* solved */
  NMPC_QP_MAX_ITERATIONS = 1,  /* QP iteration limit, iterate primal feasible: applied, usable */
  NMPC_QP_FAILURE = 2,         /* QP failed (or infeasible at its limit): nothing applied */
  NMPC_INVALID_INPUT = 3,      /* input rejected (NaN/inf, range, bounds): nothing changed */
  NMPC_NOT_PREPARED = 4,       /* feedback without preparation */
  NMPC_NUMERICAL_ERROR = 5     /* NaN/inf in integration, linearisation or a step: nothing applied */
};

#endif /* NMPC_STATUS_H */
