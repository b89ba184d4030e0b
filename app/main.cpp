#include "cli_main.h"

int main(int argc, char** argv) { return vasculab::run_cli(argc, argv); }
