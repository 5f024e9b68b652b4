// Real-time setup of the flight program on Linux: memory locked and the stack
// pre-faulted (no page faults in the loop), SCHED_FIFO, optional CPU pinning.
// Each step that the system refuses (not root, no CAP_SYS_NICE / RLIMIT_MEMLOCK,
// inside a container) is reported as a warning and the program carries on.
#pragma once

#include <string>
#include <vector>

namespace tricopter::fc {

struct RealtimeSettings {
  bool enabled = true;
  int fifo_priority = 80;  // SCHED_FIFO 1..99
  int cpu = -1;            // pin to this CPU; -1: leave the affinity alone
  std::size_t prefault_stack_bytes = 256 * 1024;
};

struct RealtimeResult {
  bool memory_locked = false, fifo = false, pinned = false;
  std::vector<std::string> warnings;
};

RealtimeResult setup_realtime(const RealtimeSettings& settings);

}  // namespace tricopter::fc
