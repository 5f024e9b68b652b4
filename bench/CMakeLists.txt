# nmpc-bench: closed-loop timing and memory of the generated solvers.
