// Shared set-ups of the aircraft model-type tests (tests/unit/models/aircraft): the default
// learning frame, trimmed once per test process (the trim is the expensive part).
#pragma once

#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "models/aircraft/learning_frame.h"

namespace safetune::aircraft::fixtures {

// The frame of LearningFrameOptions{}; a failed Create fails the calling test (and returns a
// reference the test must not reach: ASSERT on its result first where that matters).
inline const LearningFrame& DefaultFrame() {
  static const std::unique_ptr<LearningFrame> frame = [] {
    std::string why;
    std::unique_ptr<LearningFrame> f = LearningFrame::Create(LearningFrameOptions{}, &why);
    EXPECT_NE(f, nullptr) << why;
    return f;
  }();
  return *frame;
}

}  // namespace safetune::aircraft::fixtures
