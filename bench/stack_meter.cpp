#include "stack_meter.hpp"

#include <pthread.h>
#include <sys/mman.h>

#include <cstring>

namespace nmpc::bench {

// Peak stack of fn(), measured by running it on a thread whose stack we painted.
std::size_t peak_stack_bytes(const std::function<void()>& fn) {
  constexpr std::size_t kSize = 1 << 20;
  void* mem = mmap(nullptr, kSize, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (mem == MAP_FAILED) return 0;
  std::memset(mem, 0xA5, kSize);
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstack(&attr, mem, kSize);
  struct Ctx {
    const std::function<void()>* fn;
  } ctx{&fn};
  pthread_t thread;
  pthread_create(&thread, &attr, [](void* c) -> void* {
    (*static_cast<Ctx*>(c)->fn)();
    return nullptr;
  }, &ctx);
  pthread_join(thread, nullptr);
  pthread_attr_destroy(&attr);
  const auto* bytes = static_cast<const unsigned char*>(mem);
  std::size_t untouched = 0;
  while (untouched < kSize && bytes[untouched] == 0xA5) ++untouched;
  munmap(mem, kSize);
  return kSize - untouched;
}

// Peak stack of an empty thread body, subtracted from the measurements above.
std::size_t thread_baseline_stack() {
  return peak_stack_bytes([] {});
}

std::size_t body_stack_bytes(const std::function<void()>& fn) {
  const std::size_t base = thread_baseline_stack();
  const std::size_t used = peak_stack_bytes(fn);
  return used > base ? used - base : 0;
}

}  // namespace nmpc::bench
