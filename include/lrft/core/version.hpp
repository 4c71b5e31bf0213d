#pragma once
/// \file
/// The library version.

/// lrft's major version.
#define LRFT_VERSION_MAJOR 0
/// lrft's minor version.
#define LRFT_VERSION_MINOR 1
/// lrft's patch version.
#define LRFT_VERSION_PATCH 0

namespace lrft {
/// The version as "major.minor.patch".
inline constexpr const char* kVersion = "0.1.0";
}  // namespace lrft
