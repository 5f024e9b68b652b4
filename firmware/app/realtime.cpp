#include "app/realtime.hpp"

#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>

namespace tricopter::fc {
namespace {

// Touches the next `bytes` of stack so that its pages are mapped (and, after
// mlockall, locked) before the loop needs them.
__attribute__((noinline)) void prefault_stack(std::size_t bytes) {
  constexpr std::size_t kChunk = 16 * 1024;
  volatile unsigned char page[kChunk];
  for (std::size_t i = 0; i < kChunk; i += 4096) page[i] = 0;
  if (bytes > kChunk) prefault_stack(bytes - kChunk);
  page[0] = page[0];
}

}  // namespace

RealtimeResult setup_realtime(const RealtimeSettings& s) {
  RealtimeResult r;
  if (!s.enabled) return r;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
    r.memory_locked = true;
  } else {
    r.warnings.push_back(std::string("mlockall: ") + std::strerror(errno) +
                         " (run as root or raise RLIMIT_MEMLOCK); page faults may delay the loop");
  }
  prefault_stack(s.prefault_stack_bytes);
  if (s.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(s.cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) == 0) {
      r.pinned = true;
    } else {
      r.warnings.push_back("sched_setaffinity(CPU " + std::to_string(s.cpu) + "): " + std::strerror(errno));
    }
  }
  sched_param p{};
  p.sched_priority = s.fifo_priority;
  if (sched_setscheduler(0, SCHED_FIFO, &p) == 0) {
    r.fifo = true;
  } else {
    r.warnings.push_back(std::string("SCHED_FIFO: ") + std::strerror(errno) +
                         " (needs root or CAP_SYS_NICE); running with normal scheduling");
  }
  return r;
}

}  // namespace tricopter::fc
