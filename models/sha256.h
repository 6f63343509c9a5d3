// Sha256Hex: the identity of a trained artifact in provenance and logs (the SHA-256 of the file's
// bytes, lower-case hex), shared by the model types that load one.
#pragma once

#include <string>
#include <string_view>

namespace safetune {

// Lower-case hex SHA-256 of `bytes` (64 characters); empty when OpenSSL's digest fails.
std::string Sha256Hex(std::string_view bytes);

}  // namespace safetune
