// Ctrl-C handling for long runs: the first SIGINT/SIGTERM sets a flag that
// the solver callback reads (the run stops cleanly, leaving no partial
// output); a second one terminates at once.
#ifndef FULLSLAM_TOOLS_INTERRUPT_H_
#define FULLSLAM_TOOLS_INTERRUPT_H_

namespace fullslam::tools {

void InstallInterruptHandler();
bool Interrupted();
// 128 + the number of the first signal received (130 for SIGINT); 0 if none.
int InterruptExitCode();

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_INTERRUPT_H_
