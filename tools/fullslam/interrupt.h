// SIGINT/SIGTERM for every subcommand (main installs the handler before
// parsing). By default a signal removes the temporary files of the outputs
// being written (io/atomic_file.h) and exits with 128 + its number at once.
// A command whose long loop polls Interrupted() calls EnableGracefulStop():
// then the first signal only sets the flag (the run stops at the next poll
// and reports it, writing nothing), and a second one removes the temporary
// files and exits at once.
// Thread-safety: the handler and the flag are async-signal-safe; install
// once, from the main thread.
#ifndef FULLSLAM_TOOLS_INTERRUPT_H_
#define FULLSLAM_TOOLS_INTERRUPT_H_

namespace fullslam::tools {

void InstallInterruptHandler();
void EnableGracefulStop();
bool Interrupted();
// 128 + the number of the first signal received (130 for SIGINT); 0 if none.
int InterruptExitCode();

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_INTERRUPT_H_
