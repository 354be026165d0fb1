#include "fullslam/interrupt.h"

#include <unistd.h>

#include <atomic>
#include <csignal>

#include "fullslam/io/atomic_file.h"

namespace fullslam::tools {
namespace {
std::atomic<int> g_signals{0};
std::atomic<int> g_first_signal{0};
std::atomic<bool> g_graceful{false};

extern "C" void OnSignal(int signal_number) {
  int none = 0;
  g_first_signal.compare_exchange_strong(none, signal_number);
  const bool second = g_signals.fetch_add(1) >= 1;
  if (g_graceful.load() && !second) return;  // The run polls the flag and stops.
  // Leave now, and leave nothing half-written behind.
  RemoveTemporaryFilesNow();
  ::_exit(128 + signal_number);
}
}  // namespace

void InstallInterruptHandler() {
  struct sigaction action {};
  action.sa_handler = OnSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  sigaction(SIGHUP, &action, nullptr);
}

void EnableGracefulStop() { g_graceful.store(true); }

bool Interrupted() { return g_signals.load() > 0; }

int InterruptExitCode() {
  const int signal_number = g_first_signal.load();
  return signal_number == 0 ? 0 : 128 + signal_number;
}

}  // namespace fullslam::tools
