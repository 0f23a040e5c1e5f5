// ct — the command-line front of libct. Subcommands live in one file each; this file only dispatches and turns
// library errors into a message naming the culprit and a non-zero exit (2 input, 3 parameter, 4 resource).
#include <malloc.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string_view>

#include <fmt/core.h>

#include "commands.hpp"
#include "options.hpp"
#include "ct/error.hpp"
#include "ct/report.hpp"

bool& ct::app::print_config_only() {
  static bool only = false;
  return only;
}

int main(int argc, char** argv) {
  // OpenMP threads that spin while waiting at a barrier steal the core from the thread doing the work whenever the
  // machine is shared (measured here: erosion of 256³ 5.9 s spinning vs 0.29 s passive on a loaded 2-core machine).
  // libgomp reads OMP_WAIT_POLICY when it is loaded, before main(), so set it and re-execute once; a value the user
  // set is kept.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: then carry on with the default policy
  }
  // libhdf5 1.10.8 reads freed memory on some corrupt files; with these thresholds (glibc's own after one large free)
  // that memory is still mapped and the file is refused instead of crashing ct (see ct/io/hdf5.hpp).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 64 << 20);
  CLI::App app{"ct — X-ray micro-CT analysis of granular packings of hexapods and spheres (libct)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "ct " + ct::version());
  // Parameters from a TOML file, one [section] per subcommand, keys the long option names without "--" (e.g.
  // [analyze] d-mm = 3.0); values given on the command line override it. --print-config prints the effective
  // parameters of the command in the same format (a template to edit).
  app.set_config("--config", "", "read parameters from a TOML file ([analyze] d-mm = 3.0 ...); the command line overrides it");
  app.allow_config_extras(CLI::config_extras_mode::error);  // a misspelt key is an error, not silently ignored
  app.fallthrough();  // `ct analyze --config FILE ...` as well as `ct --config FILE analyze ...`
  bool print_config = false;
  app.add_flag("--print-config", print_config,
               "print the command's effective parameters (defaults, config file, command line) as a TOML config "
               "file and exit without running it");
  ct::app::add_segment(app);
  ct::app::add_demo(app);
  ct::app::add_synth(app);
  ct::app::add_dem(app);
  ct::app::add_analyze(app);
  ct::app::add_score(app);
  ct::app::add_series(app);
  ct::app::add_slices(app);
  ct::app::add_stress(app);
  ct::app::add_batch(app);
  // With --print-config the commands do not run (on_run): only their values are wanted.
  for (int k = 1; k < argc; ++k)
    if (std::string_view(argv[k]) == "--print-config") ct::app::print_config_only() = true;
  try {
    app.parse(argc, argv);
    if (print_config)
      for (const CLI::App* sub : app.get_subcommands()) fmt::print("{}", ct::app::config_section(*sub));
  } catch (const CLI::ConfigError& e) {  // CLI11 says "INI was not able to parse analyze.d-mmm": name the file too
    const CLI::Option* cfg = app.get_config_ptr();
    fmt::print(stderr, "ct: config file '{}': {} (no option or command of that name, or a wrong value)\n",
               cfg && cfg->count() ? cfg->as<std::string>() : std::string("?"), e.what());
    return e.get_exit_code();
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
