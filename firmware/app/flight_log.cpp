#include "app/flight_log.hpp"

#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

namespace tricopter::fc {

bool FlightLog::open(const std::string& path, std::string* error) {
  close();
  file_ = std::fopen(path.c_str(), "w");
  if (!file_) {
    if (error) *error = "cannot open flight log " + path + ": " + std::strerror(errno);
    return false;
  }
  std::fprintf(file_,
               "stamp_s,received_ns,sequence,mode,measurement_missing,estimator_running,latency_us,feedback_us,"
               "prepare_us,Om1,Om2,Om3,mu,phi_cmd,theta_cmd,psi_cmd,Fz_cmd,x_est,y_est,z_est,phi_est,theta_est,psi_est,"
               "KF_est,Ktau_est,nmhe_status,h_nmpc_status,l_nmpc_status,deadline_misses,flight_mode,health,"
               "x_sp,y_sp,z_sp,innovation\n");
  stop_ = false;
  head_ = tail_ = 0;
  thread_ = std::thread([this] { writer(); });
  return true;
}

void FlightLog::close() {
  if (thread_.joinable()) {
    stop_ = true;
    thread_.join();
  }
  if (file_) std::fclose(file_);
  file_ = nullptr;
}

void FlightLog::push(const LogRecord& r) {
  if (!file_) return;
  const std::size_t head = head_.load(std::memory_order_relaxed);
  const std::size_t next = (head + 1) % kCapacity;
  if (next == tail_.load(std::memory_order_acquire)) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  ring_[head] = r;
  head_.store(next, std::memory_order_release);
}

void FlightLog::write_row(const LogRecord& r) {
  const sitl::CommandMsg& c = r.command;
  std::fprintf(file_,
               "%.3f,%llu,%u,%d,%d,%d,%.2f,%.2f,%.2f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,"
               "%.6f,%.6g,%.6g,%d,%d,%d,%llu,%d,%lu,%.6f,%.6f,%.6f,%.4g\n",
               1e-9 * static_cast<double>(r.stamp_ns), static_cast<unsigned long long>(r.received_ns), r.sequence,
               static_cast<int>(c.mode), c.measurement_missing, c.estimator_running, r.latency_us, r.feedback_us,
               r.prepare_us, c.command[0], c.command[1], c.command[2], c.command[3], c.high_command[0], c.high_command[1],
               c.high_command[2], c.high_command[3], c.state_estimate[0], c.state_estimate[1], c.state_estimate[2],
               c.state_estimate[6], c.state_estimate[7], c.state_estimate[8], c.KF_estimate, c.Ktau_estimate,
               c.nmhe_status, c.h_nmpc_status, c.l_nmpc_status,
               static_cast<unsigned long long>(r.deadline_misses), c.flight_mode,
               static_cast<unsigned long>(c.health), c.setpoint_m[0], c.setpoint_m[1], c.setpoint_m[2], c.innovation);
  ++written_;
}

void FlightLog::writer() {
  // Below the loop: ordinary scheduling, lowest niceness.
  sched_param none{};
  sched_setscheduler(0, SCHED_OTHER, &none);
  setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 19);
  for (;;) {
    const bool stopping = stop_.load();
    std::size_t tail = tail_.load(std::memory_order_relaxed);
    while (tail != head_.load(std::memory_order_acquire)) {
      write_row(ring_[tail]);
      tail = (tail + 1) % kCapacity;
      tail_.store(tail, std::memory_order_release);
    }
    if (stopping) break;
    std::fflush(file_);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::fflush(file_);
}

}  // namespace tricopter::fc
