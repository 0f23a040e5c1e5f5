// ct demo: the embedded default job (filled in once the renderer lands).
#include <fmt/core.h>

#include "commands.hpp"

namespace ct::app {

void add_demo(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "run the chain on an embedded synthetic hexapod scene");
  cmd->callback([] { fmt::print("demo: not yet\n"); });
}

}  // namespace ct::app
