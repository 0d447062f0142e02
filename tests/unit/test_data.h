// Locating recorded data for tests: ../shared/data (CANYON_SHARED_DATA) and tests/data.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace canyon::testing {

inline std::string shared_data(const std::string& rel) {
  return (std::filesystem::path(CANYON_SHARED_DATA) / rel).string();
}
inline std::string test_data(const std::string& rel) {
  return (std::filesystem::path(CANYON_TEST_DATA) / rel).string();
}

}  // namespace canyon::testing

// Skips the current test with a clear message when a shared-data file is absent.
#define CANYON_REQUIRE_SHARED(rel)                                                         \
  do {                                                                                     \
    if (!std::filesystem::exists(::canyon::testing::shared_data(rel))) {                   \
      GTEST_SKIP() << "shared data not found: " << ::canyon::testing::shared_data(rel)      \
                   << " (set -DCANYON_SHARED_DATA=<path to shared/data>)";                 \
    }                                                                                      \
  } while (0)
