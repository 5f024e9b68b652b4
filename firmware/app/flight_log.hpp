// The flight log: one fixed-size record per sample, put into a ring buffer in
// fixed memory by the loop (never blocks, never allocates: a full ring drops
// the record and counts it) and written to a CSV file by a low-priority thread.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>

#include "hal/hal.hpp"

namespace tricopter::fc {

class FlightLog final : public LogSink {
 public:
  static constexpr std::size_t kCapacity = 1024;  // 10 s at 100 Hz

  FlightLog() = default;
  ~FlightLog() { close(); }
  FlightLog(const FlightLog&) = delete;
  FlightLog& operator=(const FlightLog&) = delete;

  // Opens `path` and starts the writer thread (lowered priority). false with
  // a message on failure.
  bool open(const std::string& path, std::string* error);
  // Stops the writer after it has drained the ring, and closes the file.
  void close();
  bool is_open() const { return file_ != nullptr; }

  // From the loop: a copy into the ring, or a count if it is full.
  void push(const LogRecord& r) override;
  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }
  std::uint64_t written() const { return written_; }

 private:
  void writer();
  void write_row(const LogRecord& r);

  std::array<LogRecord, kCapacity> ring_{};
  std::atomic<std::size_t> head_{0}, tail_{0};  // single producer (loop), single consumer (writer)
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> dropped_{0};
  std::uint64_t written_ = 0;
  std::FILE* file_ = nullptr;
  std::thread thread_;
};

}  // namespace tricopter::fc
