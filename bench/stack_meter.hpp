// Peak stack use of a piece of code, measured by stack painting: the code runs
// on a thread whose stack (1 MiB, mmap'd) was filled with a pattern first; the
// bytes no longer holding the pattern afterwards are the deepest the stack
// went. Used by nmpc-bench (each solver's preparation + feedback) and fc-probe
// (one FlightLoop step), on the host and, under qemu-aarch64, on the target.
#pragma once

#include <cstddef>
#include <functional>

namespace nmpc::bench {

// Bytes of the painted stack that fn() touched, including what the thread's
// start-up and glibc's thread descriptor use (thread_baseline_stack()).
// 0 if the stack could not be mapped. fn() must stay well below 1 MiB.
std::size_t peak_stack_bytes(const std::function<void()>& fn);

// Peak stack of an empty thread body, to subtract from peak_stack_bytes().
std::size_t thread_baseline_stack();

// peak_stack_bytes(fn) less thread_baseline_stack(): what fn() itself used
// (0 if the stack could not be mapped).
std::size_t body_stack_bytes(const std::function<void()>& fn);

}  // namespace nmpc::bench
