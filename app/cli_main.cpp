#include "cli_main.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <new>

#include "vasculab/common/error.h"
#include "vasculab/haptics/cli.h"
#include "vasculab/modeller/cli.h"
#include "vasculab/scenarios/cli.h"
#include "vasculab/simulator/cli.h"

namespace vasculab {

namespace {
void print_error(const std::string& message) { std::fprintf(stderr, "vasculab: error: %s\n", message.c_str()); }
}  // namespace

int run_cli(int argc, char** argv) {
  CLI::App app{"Vasculab: vessel models from CT/MR angiography, and a catheter simulator on them.\n"
               "Coordinates are LPS millimetres everywhere."};
  app.name("vasculab");
  app.set_version_flag("--version", "vasculab 0.1.0");
  app.require_subcommand(1);
  app.fallthrough();
  register_modeller_commands(app);
  register_simulator_commands(app);
  register_haptics_commands(app);
  register_scenarios_commands(app);
  try {
    app.parse(argc, argv);  // subcommands run from their callbacks
    return 0;
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // usage errors: CLI11 names the option; say what is accepted through --help
    print_error(std::string(e.what()) + " (see --help)");
    return 2;
  } catch (const InputError& e) {
    print_error(e.what());
    return 2;
  } catch (const std::bad_alloc&) {
    print_error("out of memory");
    return 1;
  } catch (const std::exception& e) {
    print_error(e.what());
    return 1;
  }
}

}  // namespace vasculab
