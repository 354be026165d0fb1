// The eleven subcommands of `fullslam`, for the CLI tests that must cover each.
#ifndef FULLSLAM_TESTS_TESTING_CLI_COMMANDS_H_
#define FULLSLAM_TESTS_TESTING_CLI_COMMANDS_H_

namespace fullslam::testing {

inline constexpr const char* kCliCommands[] = {"optimize",
                                               "simulate",
                                               "import",
                                               "extract",
                                               "ekf",
                                               "run",
                                               "consistency",
                                               "campaign",
                                               "corrupt",
                                               "eval",
                                               "plot"};

}  // namespace fullslam::testing

#endif  // FULLSLAM_TESTS_TESTING_CLI_COMMANDS_H_
