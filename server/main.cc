// The `safetune` executable: a thin main over safetune_server.
#include "server/cli/commands.h"

int main(int argc, char** argv) { return safetune::cli::RunCli(argc, argv); }
