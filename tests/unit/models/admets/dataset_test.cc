#include "models/admets/dataset.h"

#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "tests/shared_data.h"

namespace safetune::admets {
namespace {

TEST(Dataset, ReadsTheSixRatDataset) {
  const std::optional<std::string> text = shared_data::SixRatsCsv();
  if (!text) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  DatasetSummary summary;
  std::optional<Dataset> d = ParseDatasetCsv(*text, {}, &summary);
  ASSERT_TRUE(d) << summary.message << " at line " << summary.line;
  EXPECT_EQ(d->rows(), 163);
  EXPECT_EQ(d->subjects.size(), 6u);
  EXPECT_EQ(d->subjects.at("ARN081").size(), 47u);
  EXPECT_EQ(d->subjects.at("ARN052").front().amplitude, 1.67);
  EXPECT_DOUBLE_EQ(d->subjects.at("ARN052").front().ds, 0.257683);
}

TEST(Dataset, ConfigurableColumnsCrlfBomAndQuotes) {
  DatasetOptions o;
  o.subject_column = "subject";
  o.amplitude_column = "amplitude";
  o.ds_column = "score";
  DatasetSummary s;
  auto d = ParseDatasetCsv(
      "\xEF\xBB\xBFscore,subject,amplitude\r\n0.5,\"r1\",1.0\r\n\r\n-1,r2,0\r\n", o, &s);
  ASSERT_TRUE(d) << s.message;
  EXPECT_EQ(d->subjects.at("r1").at(0).ds, 0.5);
  EXPECT_EQ(d->subjects.at("r2").at(0).amplitude, 0.0);
}

TEST(Dataset, ErrorsNameTheLineAndTheProblem) {
  DatasetSummary s;
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v\nA,1\n", {}, &s));
  EXPECT_EQ(s.status, DatasetStatus::kMissingColumn);
  EXPECT_NE(s.message.find("'ds'"), std::string::npos);
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,1,0.2\nA,x,0.1\n", {}, &s));
  EXPECT_EQ(s.status, DatasetStatus::kBadRow);
  EXPECT_EQ(s.line, 3);
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,1,1.5\n", {}, &s));
  EXPECT_NE(s.message.find("[-1, 1]"), std::string::npos);
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,1,nan\n", {}, &s));
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,-1,0\n", {}, &s));
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,1\n", {}, &s));
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\n", {}, &s));
  EXPECT_EQ(s.status, DatasetStatus::kEmpty);
  EXPECT_FALSE(ParseDatasetCsv("", {}, &s));
  DatasetOptions tiny;
  tiny.max_rows = 1;
  EXPECT_FALSE(ParseDatasetCsv("rat_id,amplitude_v,ds\nA,1,0\nA,2,0\n", tiny, &s));
  EXPECT_EQ(s.status, DatasetStatus::kTooLarge);
  DatasetOptions same;
  same.ds_column = "rat_id";
  EXPECT_FALSE(ParseDatasetCsv("rat_id\n", same, &s));
  EXPECT_EQ(s.status, DatasetStatus::kInvalidOptions);
}

}  // namespace
}  // namespace safetune::admets
