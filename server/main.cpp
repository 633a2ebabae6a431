// smiled — command-line entry point. Parses flags (CLI11, with SMILED_* environment
// overrides) and hands over to the subcommand.
#include <cstdio>

#include <CLI/CLI.hpp>

int main(int argc, char** argv) {
  CLI::App app{"smiled: varied facial expressions with a targeted level of happiness"};
  app.require_subcommand(1);
  auto* version = app.add_subcommand("version", "Print the version and exit");
  version->callback([] { std::printf("smiled %s\n", SMILED_VERSION); });
  CLI11_PARSE(app, argc, argv);
  return 0;
}
