// The ADMETS policies by name (models/admets/admets_policies.h): the shipped artifacts load
// with their hash, a missing artifact refuses its policy with a reason (never another rule), a
// malformed one refuses the load naming the file, and every listed name builds the policy of
// that name.
#include "models/admets/admets_policies.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "models/sha256.h"
#include "tests/testing/temp_dir.h"

namespace safetune::admets {
namespace {

namespace fs = std::filesystem;

const fs::path kShipped = fs::path(SAFETUNE_SOURCE_DIR) / "models" / "admets";

class AdmetsPoliciesTest : public ::testing::Test {
 protected:
  const fixtures::TempDir tmp_{"admets_policies"};
  const fs::path& dir_ = tmp_.path();
};

TEST_F(AdmetsPoliciesTest, TheShippedArtifactsLoadWithTheFilesHash) {
  std::string why;
  const std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(kShipped, &why);
  ASSERT_TRUE(art) << why;
  ASSERT_NE(art->acquisition, nullptr);
  ASSERT_NE(art->lal, nullptr);
  ASSERT_NE(art->metabo_prior, nullptr);
  EXPECT_TRUE(art->metabo_prior->IsValid(&why)) << why;
  std::ifstream in(kShipped / "acquisition.json", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(art->acquisition_sha256, Sha256Hex(bytes));
  EXPECT_EQ(art->acquisition_sha256.size(), 64u);
  EXPECT_TRUE(art->acquisition_metadata.is_object());
  // Every listed name builds the policy of that name.
  for (std::string_view name : AdmetsPolicyNames()) {
    const std::unique_ptr<policy::Policy> p = MakeAdmetsPolicy(name, *art, {}, &why);
    ASSERT_NE(p, nullptr) << name << ": " << why;
    EXPECT_EQ(p->name(), name);
  }
}

TEST_F(AdmetsPoliciesTest, TheNamesAreUniqueMetaFirstRandomLastAndMetaIsTheDefault) {
  const std::vector<std::string_view>& names = AdmetsPolicyNames();
  EXPECT_EQ(std::set<std::string_view>(names.begin(), names.end()).size(), names.size());
  EXPECT_EQ(names.front(), "meta");
  EXPECT_EQ(names.back(), "random");
  EXPECT_EQ(kDefaultAdmetsPolicy, "meta");
}

TEST_F(AdmetsPoliciesTest, AnEmptyDirectoryRefusesTheTrainedPoliciesAndKeepsTheRest) {
  std::string why;
  const std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(dir_, &why);
  ASSERT_TRUE(art) << why;
  EXPECT_EQ(art->acquisition, nullptr);
  EXPECT_EQ(art->lal, nullptr);
  EXPECT_NE(art->metabo_prior, nullptr);  // estimated at load, never a file
  EXPECT_EQ(MakeAdmetsPolicy("meta", *art, {}, &why), nullptr);
  EXPECT_NE(why.find("acquisition.json"), std::string::npos) << why;
  EXPECT_NE(why.find(dir_.string()), std::string::npos) << why;
  EXPECT_EQ(MakeAdmetsPolicy("lal", *art, {}, &why), nullptr);
  EXPECT_NE(why.find("lal_forest.dat"), std::string::npos) << why;
  for (std::string_view name : {"bao", "safeopt", "metabo", "uncertainty", "diversity", "random"}) {
    const std::unique_ptr<policy::Policy> p = MakeAdmetsPolicy(name, *art, {}, &why);
    ASSERT_NE(p, nullptr) << name << ": " << why;
    EXPECT_EQ(p->name(), name);
  }
}

TEST_F(AdmetsPoliciesTest, UnknownNamesAndBadOptionsAreRefusedWithAReason) {
  std::string why;
  const std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(dir_, &why);
  ASSERT_TRUE(art) << why;
  EXPECT_EQ(MakeAdmetsPolicy("gp-ucb", *art, {}, &why), nullptr);
  EXPECT_NE(why.find("unknown policy 'gp-ucb'"), std::string::npos) << why;
  EXPECT_NE(why.find(" meta "), std::string::npos) << why;  // the allowed names are listed
  EXPECT_EQ(MakeAdmetsPolicy("bao", *art, {.lambda1 = -1.0}, &why), nullptr);
  EXPECT_NE(why.find("lambda1"), std::string::npos) << why;
  EXPECT_FALSE(LoadAdmetsArtifacts(dir_ / "absent", &why));
  EXPECT_NE(why.find("does not exist"), std::string::npos) << why;
}

TEST_F(AdmetsPoliciesTest, AMalformedArtifactFailsTheLoadNamingTheFile) {
  std::string why;
  std::ofstream(dir_ / "acquisition.json") << "{\"format_version\": ";
  EXPECT_FALSE(LoadAdmetsArtifacts(dir_, &why));
  EXPECT_EQ(why, (dir_ / "acquisition.json").string() + ": not valid JSON");
  fs::remove(dir_ / "acquisition.json");
  std::ofstream(dir_ / "lal_forest.dat") << "not a forest";
  EXPECT_FALSE(LoadAdmetsArtifacts(dir_, &why));
  EXPECT_EQ(why.rfind((dir_ / "lal_forest.dat").string() + ": ", 0), 0u) << why;
}

}  // namespace
}  // namespace safetune::admets
