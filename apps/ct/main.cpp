// ct — the command-line front of libct. Subcommands live in one file each; this file only dispatches and turns
// library errors into a message naming the culprit and a non-zero exit (2 input, 3 parameter, 4 resource).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/error.hpp"
#include "ct/report.hpp"

int main(int argc, char** argv) {
  // OpenMP threads that spin while waiting at a barrier steal the core from the thread doing the work whenever the
  // machine is shared (measured here: erosion of 256³ 5.9 s spinning vs 0.29 s passive on a loaded 2-core machine).
  // libgomp reads OMP_WAIT_POLICY when it is loaded, before main(), so set it and re-execute once; a value the user
  // set is kept.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: then carry on with the default policy
  }
  CLI::App app{"ct — X-ray micro-CT analysis of granular packings of hexapods and spheres (libct)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "ct " + ct::version());
  ct::app::add_segment(app);
  ct::app::add_demo(app);
  ct::app::add_synth(app);
  ct::app::add_dem(app);
  ct::app::add_analyze(app);
  ct::app::add_score(app);
  ct::app::add_series(app);
  ct::app::add_batch(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const ct::InputError& e) {
    fmt::print(stderr, "ct: input error: {}\n", e.what());
    return 2;
  } catch (const ct::ParameterError& e) {
    fmt::print(stderr, "ct: parameter error: {}\n", e.what());
    return 3;
  } catch (const ct::ResourceError& e) {
    fmt::print(stderr, "ct: resource error: {}\n", e.what());
    return 4;
  } catch (const std::exception& e) {
    fmt::print(stderr, "ct: error: {}\n", e.what());
    return 1;
  }
  return 0;
}
