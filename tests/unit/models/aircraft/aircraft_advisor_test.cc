// AircraftAdvisor with the trained meta network (issue 13): LoadAdvisor reads and validates
// models/aircraft/acquisition.json, meta decides with it (its hash in the provenance) and a fresh
// load (a restart) gives the same suggestion for the same history; a missing, corrupt or
// mismatched file leaves meta unavailable with a message naming the file, and the baselines
// served. The history is a damaged GTM flown by GtmPlant, told as the API stores it.
#include "models/aircraft/aircraft_advisor.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "models/aircraft/aircraft_model_type.h"
#include "models/aircraft/plant.h"

namespace safetune::aircraft {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

const fs::path kShippedDir = fs::path(SAFETUNE_SOURCE_DIR) / "models" / "aircraft";

json StateJson(const Eigen::VectorXd& obs) {
  json s = json::object();
  for (int i = 0; i < 14; ++i) s[StateNames()[static_cast<std::size_t>(i)]] = obs(i);
  return s;
}

// A session of the default configuration (T = 2) on a GTM with 5 % of the left wing tip off:
// `decisions` told observations of small deterministic excitations, and the state after them.
SessionSnapshot FlownSession(const std::string& policy, int decisions) {
  SessionSnapshot s;
  s.session_id = "ses_meta_test";
  s.seed = 7;
  s.policy = policy;
  FieldError fe;
  const std::optional<SessionConfig> config =
      AircraftModelType().ValidateConfig(nullptr, nullptr, nullptr, &fe);
  EXPECT_TRUE(config.has_value()) << fe.message;
  s.config = *config;
  std::string why;
  const std::shared_ptr<const LearningFrame> frame =
      AircraftModelType::FrameFor(AircraftModelType::ConfigOf(s.config), &why);
  EXPECT_NE(frame, nullptr) << why;
  std::unique_ptr<GtmPlant> plant = GtmPlant::Create(GtmPlantOptions{}, &why);
  EXPECT_NE(plant, nullptr) << why;
  DamageVector damage;
  damage.wing_tip_fraction = 0.05;
  EXPECT_TRUE(plant->Reset(damage).ok());
  const double u[3][2][4] = {{{0.1, 0, 0, 0}, {-0.1, 0.1, 0, 0}},
                             {{0, -0.1, 0.1, 0}, {0.05, 0, -0.1, 0.05}},
                             {{0, 0.05, 0, -0.05}, {0, 0, 0, 0}}};
  for (int d = 0; d < decisions; ++d) {
    json steps = json::array();
    json states = json::array({StateJson(plant->Observe())});
    for (int k = 0; k < 2; ++k) {
      const Eigen::VectorXd scaled = Eigen::Map<const Eigen::VectorXd>(u[d % 3][k], 4);
      steps.push_back(StepJson(*frame, scaled));
      const Eigen::VectorXd physical = PhysicalOf(steps.back());
      for (int i = 0; i < frame->plant_steps_per_action(); ++i) {
        EXPECT_TRUE(plant->Step(physical).ok());
      }
      states.push_back(StateJson(plant->Observe()));
    }
    s.observations.push_back({json{{"steps", steps}}, json{{"states", states}}, "completed"});
  }
  s.observation_count = static_cast<std::int64_t>(s.observations.size());
  s.state = StateJson(plant->Observe());
  return s;
}

std::unique_ptr<const Advisor> Load(const fs::path& dir, ModelType::AdvisorLoad* out = nullptr) {
  ModelType::AdvisorLoad load = AircraftModelType().LoadAdvisor(dir);
  std::unique_ptr<const Advisor> advisor = std::move(load.advisor);
  if (out != nullptr) *out = std::move(load);
  return advisor;
}

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() /
            ("aircraft_advisor_test_" +
             std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  void Write(const std::string& text) const {
    std::ofstream(path_ / "acquisition.json", std::ios::binary | std::ios::trunc) << text;
  }

 private:
  fs::path path_;
};

TEST(AircraftMetaArtifact, TheShippedNetworkLoadsForHorizonTwo) {
  std::string why;
  const std::optional<AircraftMetaArtifact> meta = LoadAircraftMetaArtifact(kShippedDir, &why);
  ASSERT_TRUE(meta.has_value()) << why;
  EXPECT_NE(meta->network, nullptr);
  EXPECT_EQ(meta->horizon, 2);
  EXPECT_EQ(meta->sha256.size(), 64u);
  EXPECT_TRUE(meta->metadata.contains("episodes"));
  ModelType::AdvisorLoad load;
  const std::unique_ptr<const Advisor> advisor = Load(kShippedDir, &load);
  EXPECT_FALSE(load.warning) << load.log_message;
  EXPECT_EQ(load.log_fields.at("acquisition_sha256"), meta->sha256);
  ASSERT_NE(advisor, nullptr);
  EXPECT_TRUE(advisor->CheckPolicy("meta", 1.0).IsUsable());
  // The default stays a baseline and is usable whatever was loaded (aircraft_advisor.h).
  EXPECT_EQ(advisor->DefaultPolicy(), "uncertainty");
  EXPECT_EQ(advisor->DefaultPolicy(), AircraftModelType().DefaultPolicy());
  EXPECT_TRUE(advisor->CheckPolicy(advisor->DefaultPolicy(), 1.0).IsUsable());
}

TEST(AircraftAdvisorMeta, SuggestsWithTheShippedNetworkAndReproducesAfterARestart) {
  const SessionSnapshot s = FlownSession("meta", 3);
  const std::unique_ptr<const Advisor> advisor = Load(kShippedDir);
  ASSERT_NE(advisor, nullptr);
  const Advice a = advisor->Suggest(s);
  ASSERT_TRUE(a.IsUsable()) << a.BriefReport();
  ASSERT_EQ(a.setting.at("steps").size(), 2u);
  const AircraftMetaArtifact* meta = dynamic_cast<const AircraftAdvisor&>(*advisor).meta();
  ASSERT_NE(meta, nullptr);
  EXPECT_EQ(a.provenance.at("policy"), "meta");
  EXPECT_EQ(a.provenance.at("artifact").at("sha256"), meta->sha256);
  EXPECT_EQ(a.provenance.at("artifact").at("file"), "acquisition.json");
  EXPECT_FALSE(a.provenance.at("q").is_null()) << "meta solves the MILP over its Q";
  EXPECT_FALSE(a.provenance.at("milp").is_null());
  EXPECT_GT(a.provenance.at("timing_ms").at("encode").get<double>(), 0.0) << "the LSTM ran";
  // A restart: a new load of the same file, the same history and state, the same suggestion
  // (the seed derives from the snapshot; a MILP stopped by its time limit is the one exception,
  // and provenance says so).
  const std::unique_ptr<const Advisor> again = Load(kShippedDir);
  const Advice b = again->Suggest(s);
  ASSERT_TRUE(b.IsUsable()) << b.BriefReport();
  if (!a.provenance.at("time_limited").get<bool>() &&
      !b.provenance.at("time_limited").get<bool>()) {
    EXPECT_EQ(a.setting, b.setting);
    EXPECT_EQ(a.provenance.at("q"), b.provenance.at("q"));
  }
  // The network matters: the same snapshot under the baselines' MILP (passive, λ1 = 0) carries
  // no artifact.
  SessionSnapshot passive = s;
  passive.policy = "passive";
  const Advice p = advisor->Suggest(passive);
  ASSERT_TRUE(p.IsUsable()) << p.BriefReport();
  EXPECT_TRUE(p.provenance.at("artifact").is_null());
}

TEST(AircraftAdvisorMeta, AMissingCorruptOrMismatchedFileLeavesMetaUnavailableNamingIt) {
  const SessionSnapshot meta_session = FlownSession("meta", 3);
  SessionSnapshot baseline = meta_session;
  baseline.policy = "uncertainty";
  std::string shipped;
  {
    std::ifstream in(kShippedDir / "acquisition.json", std::ios::binary);
    shipped.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  ASSERT_FALSE(shipped.empty());
  json wrong_shape = json::parse(shipped);
  wrong_shape["network"]["architecture"]["outcome_size"] = 12;
  struct Case {
    const char* what;
    std::string text;  // empty: no file
    const char* says;
  };
  const Case cases[] = {
      {"missing", "", "does not exist"},
      {"truncated", shipped.substr(0, shipped.size() / 2), "not valid JSON"},
      {"not an artifact", R"({"kind": "admets_acquisition", "format_version": 1})", "kind"},
      {"wrong shape", wrong_shape.dump(), "network"},
  };
  for (const Case& c : cases) {
    TempDir dir;
    if (!c.text.empty()) dir.Write(c.text);
    ModelType::AdvisorLoad load;
    const std::unique_ptr<const Advisor> advisor = Load(dir.path(), &load);
    ASSERT_NE(advisor, nullptr) << c.what << ": the baselines are still served";
    EXPECT_TRUE(load.warning) << c.what;
    const std::string file = (dir.path() / "acquisition.json").string();
    EXPECT_NE(load.log_message.find(file), std::string::npos) << c.what << ": " << load.log_message;
    EXPECT_NE(load.log_message.find(c.says), std::string::npos)
        << c.what << ": " << load.log_message;

    const PolicyCheck check = advisor->CheckPolicy("meta", 1.0);
    EXPECT_EQ(check.status, PolicyCheck::Status::kUnavailable) << c.what;
    EXPECT_NE(check.message.find(file), std::string::npos) << c.what << ": " << check.message;
    const Advice a = advisor->Suggest(meta_session);
    EXPECT_EQ(a.status, Advice::Status::kPolicyUnavailable) << c.what << ": " << a.BriefReport();
    EXPECT_EQ(a.code, "policy_unavailable");
    EXPECT_NE(a.message.find(file), std::string::npos) << c.what << ": " << a.message;
    EXPECT_NE(a.message.find(c.says), std::string::npos) << c.what << ": " << a.message;

    EXPECT_TRUE(advisor->CheckPolicy("uncertainty", 1.0).IsUsable()) << c.what;
    const Advice b = advisor->Suggest(baseline);
    EXPECT_TRUE(b.IsUsable()) << c.what << ": " << b.BriefReport();
  }
}

TEST(AircraftAdvisorMeta, ASessionOfAnotherHorizonIsToldTheNetworksHorizon) {
  const std::unique_ptr<const Advisor> advisor = Load(kShippedDir);
  SessionSnapshot s = FlownSession("meta", 3);
  s.config.space["horizon"] = 3;  // the network's Q takes 4·2 inputs
  const Advice a = advisor->Suggest(s);
  EXPECT_EQ(a.status, Advice::Status::kPolicyUnavailable) << a.BriefReport();
  EXPECT_NE(a.message.find("horizon 2"), std::string::npos) << a.message;
  EXPECT_NE(a.message.find("space.horizon is 3"), std::string::npos) << a.message;
}

}  // namespace
}  // namespace safetune::aircraft
