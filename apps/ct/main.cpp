// ct — the command-line front of libct. Subcommands live in one file each; this file only dispatches.
#include <CLI/CLI.hpp>
#include <fmt/core.h>

#include "ct/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{"ct — X-ray micro-CT analysis of granular packings (libct)"};
  app.require_subcommand(1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return 0;
}
