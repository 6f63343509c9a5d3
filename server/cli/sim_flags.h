// Flag helpers shared by the `safetune sim ...` commands: a text file's contents, the --damage
// flag of the aircraft commands (inline JSON or @FILE), and a secret flag (--token T or @FILE)
// that keeps the token out of the process list.
//
//   aircraft::DamageVector damage;
//   if (!ParseDamageFlag(*args, "damage", &damage, &why)) { std::cerr << why; return 2; }
#pragma once

#include <string>

#include "models/aircraft/damage.h"
#include "server/cli/args.h"

namespace safetune::cli {

// The whole file; false and *why ("cannot read 'PATH'") when it cannot be read.
bool ReadTextFile(const std::string& path, std::string* text, std::string* why);

// Parses the flag `name` as a damage vector (JSON text, or @FILE holding it); an absent flag is
// the intact aircraft. *why names the field at fault.
bool ParseDamageFlag(const ParsedArgs& args, const std::string& name,
                     aircraft::DamageVector* damage, std::string* why);

// The flag's value, or with a leading '@' the first line of that file (trailing whitespace
// removed). False and *why when the file cannot be read or the value is empty.
bool ReadSecretFlag(const ParsedArgs& args, const std::string& name, std::string* value,
                    std::string* why);

}  // namespace safetune::cli
