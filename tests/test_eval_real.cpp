// The real-data evaluation (tools/eval/real.hpp): KITTI object boxes as point
// labels, the revisit's ground truth and ranks on constructed segments, and
// the shipped model's figures on the real scans in ../shared.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include "core/config/config.hpp"
#include "core/io/kitti.hpp"
#include "test_support.hpp"
#include "tools/eval/real.hpp"

namespace segmap::eval {
namespace {

using test::shared_path;

void write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// R0_rect the identity and Tr the axis change velodyne (x forward, y left, z up)
// -> camera (x right, y down, z forward), so that the boxes can be checked by hand.
const char* kCalib =
    "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n"
    "R0_rect: 1 0 0 0 1 0 0 0 1\n"
    "Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n";

TEST(RealEval, BoxesLabelThePointsInsideThem) {
  const std::string dir = test::temp_dir("boxes");
  write(dir + "/calib.txt", kCalib);
  // A car 10 m ahead facing the camera's x axis (length along camera x = -y of
  // the velodyne), a pedestrian turned by 90 degrees 5 m ahead, a DontCare.
  write(dir + "/label.txt",
        "Car 0 0 0 0 0 10 10 1.5 1.8 4.0 0 1.7 10 0\n"
        "Pedestrian 0 0 0 0 0 10 10 1.8 0.6 1.2 2 1.7 5 1.5707963\n"
        "DontCare -1 -1 -10 0 0 10 10 -1 -1 -1 -1000 -1000 -1000 -10\n");
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> x(0, 15), y(-4, 4), z(-2.5, 1);
  PointCloud scan;
  for (int i = 0; i < 20000; ++i) scan.push_back(x(rng), y(rng), z(rng));
  auto labels = labels_from_boxes(scan, dir + "/label.txt", dir + "/calib.txt", 0.0);
  ASSERT_TRUE(labels.ok()) << labels.error();
  size_t cars = 0, people = 0;
  for (size_t i = 0; i < scan.size(); ++i) {
    const float px = scan.x[i], py = scan.y[i], pz = scan.z[i];
    // By hand: camera (u, v, w) = (-py, -pz, px); the box's bottom face at camera y = 1.7.
    const bool car = std::abs(-py - 0) <= 2.0f && std::abs(px - 10) <= 0.9f && -pz - 1.7f >= -1.5f && -pz - 1.7f <= 0;
    // Turned by 90 degrees: its length (1.2) along the camera's z, its width (0.6) along x.
    const bool person = std::abs(px - 5) <= 0.6f && std::abs(-py - 2) <= 0.3f && -pz - 1.7f >= -1.8f && -pz - 1.7f <= 0;
    const uint32_t want = car ? (10u | 1u << 16) : person ? (30u | 2u << 16) : 0u;
    EXPECT_EQ((*labels)[i], want) << "point " << px << " " << py << " " << pz;
    cars += car;
    people += person;
  }
  EXPECT_GT(cars, 100u);
  EXPECT_GT(people, 10u);
  // A margin takes in points just outside.
  PointCloud near;
  near.push_back(10.95f, 0.f, -1.0f);
  auto wide = labels_from_boxes(near, dir + "/label.txt", dir + "/calib.txt", 0.1);
  ASSERT_TRUE(wide.ok());
  EXPECT_EQ(io::semantic_class((*wide)[0]), 10);
  write(dir + "/bad.txt", "Car 0 0 0 0 0 10 10 1.5 1.8\n");
  auto bad = labels_from_boxes(scan, dir + "/bad.txt", dir + "/calib.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.error(), ::testing::HasSubstr("bad.txt:1: expected a type and 14 numbers"));
}

// A segment of `n` points on a 0.1 m grid in a plane, starting at `origin`.
dataset::Observation planar(const Eigen::Vector3f& origin, int n, uint16_t run) {
  dataset::Observation o;
  o.run = run;
  for (int i = 0; i < n; ++i) o.points.push_back(origin + Eigen::Vector3f(0.1f * float(i % 20), 0, 0.1f * float(i / 20)));
  Eigen::Vector3f c = Eigen::Vector3f::Zero();
  for (const auto& p : o.points) c += p / float(n);
  o.centroid = c;
  return o;
}

void add(RealSegments* s, dataset::Observation o, uint16_t cls, uint16_t instance) {
  o.sequence = static_cast<uint32_t>(s->data.observations.size());
  s->data.observations.push_back(std::move(o));
  s->label.push_back(cls | uint32_t(instance) << 16);
  s->kitti_class.push_back(cls);
  s->purity.push_back(1.f);
  s->truth.push_back(dataset::semantic_of_kitti_class(cls));
}

TEST(RealEval, RevisitTruthFollowsInstancesAndOverlap) {
  RealSegments s;
  const uint16_t a = 0, b = 1, far = 2;
  add(&s, planar({0, 0, 0}, 200, b), 10, 5);      // 0: a car, instance 5
  add(&s, planar({20, 0, 0}, 200, b), 50, 0);     // 1: a facade
  add(&s, planar({40, 0, 0}, 200, b), 70, 0);     // 2: a bush
  add(&s, planar({8, 3, 0}, 200, a), 10, 5);      // 3: the same car seen from its other side: positive of 0
  add(&s, planar({20.05f, 0, 0}, 200, a), 50, 0); // 4: the facade again: positive of 1
  add(&s, planar({20, 0, 0}, 200, a), 70, 0);     // 5: vegetation on the facade's points: left out for 1
  add(&s, planar({41.75f, 0, 0}, 200, a), 70, 0); // 6: a quarter of the bush: left out for 2
  add(&s, planar({0, 0.05f, 0}, 200, a), 10, 9);  // 7: another car where 0 is: left out for 0
  add(&s, planar({20, 0, 0}, 200, far), 50, 0);   // 8: a distractor on the facade's very points: negative
  const RevisitTruth t = revisit_truth(s, a, b, {far});
  ASSERT_EQ(t.later, (std::vector<size_t>{0, 1, 2}));
  EXPECT_EQ(t.database, (std::vector<size_t>{3, 4, 5, 6, 7, 8}));
  EXPECT_EQ(t.positives[0], (std::vector<size_t>{3}));
  EXPECT_EQ(t.left_out[0], (std::vector<size_t>{7}));
  EXPECT_EQ(t.positives[1], (std::vector<size_t>{4}));
  EXPECT_EQ(t.left_out[1], (std::vector<size_t>{5}));
  EXPECT_TRUE(t.positives[2].empty());
  EXPECT_EQ(t.left_out[2], (std::vector<size_t>{6}));
}

TEST(RealEval, RanksCountTheNegativesNearerThanTheNearestPositive) {
  std::mt19937 rng(11);
  std::normal_distribution<float> g;
  for (int trial = 0; trial < 200; ++trial) {
    const size_t n = 30, dim = 4;
    Descriptors d;
    d.dim = dim;
    for (size_t i = 0; i < n * dim; ++i) d.values.push_back(g(rng));
    RevisitTruth t;
    for (size_t i = 0; i < 5; ++i) t.later.push_back(i);
    for (size_t i = 5; i < n; ++i) t.database.push_back(i);
    for (size_t q = 0; q < t.later.size(); ++q) {
      std::vector<size_t> pos, out;
      for (size_t k : t.database) {
        const int r = int(rng() % 10);
        if (r == 0) pos.push_back(k);
        else if (r == 1) out.push_back(k);
      }
      t.positives.push_back(pos);
      t.left_out.push_back(out);
    }
    const RevisitRetrieval r = revisit_retrieval(t, d);
    // Independently: walk the database nearest first, skip what is left out, stop at a positive.
    std::vector<size_t> want;
    std::vector<float> pos_d, neg_d;
    for (size_t q = 0; q < t.later.size(); ++q) {
      std::vector<std::pair<float, size_t>> order;
      for (size_t k : t.database) order.push_back({l2(d.row(t.later[q]), d.row(k), dim), k});
      std::sort(order.begin(), order.end());
      size_t rank = 0;
      bool found = false;
      for (const auto& [dist, k] : order) {
        const auto& out = t.left_out[q];
        const auto& pos = t.positives[q];
        if (std::find(out.begin(), out.end(), k) != out.end()) continue;
        const bool p = std::find(pos.begin(), pos.end(), k) != pos.end();
        (p ? pos_d : neg_d).push_back(dist);
        if (!found) ++rank;
        if (p) found = true;
      }
      if (found) want.push_back(rank);
    }
    ASSERT_EQ(r.ranks, want);
    size_t correct2 = 0;  // twice the pairs ordered correctly, ties counted half
    for (float p : pos_d)
      for (float q : neg_d) correct2 += p < q ? 2 : p == q ? 1 : 0;
    if (!pos_d.empty() && !neg_d.empty()) {
      EXPECT_NEAR(r.auc, double(correct2) / (2.0 * double(pos_d.size() * neg_d.size())), 1e-9);
    }
    EXPECT_EQ(r.queries, want.size());
    if (!want.empty()) {
      EXPECT_EQ(r.max_rank, *std::max_element(want.begin(), want.end()));
    }
  }
}

// The shipped configuration and model, with its path made absolute.
Config shipped_config() {
  auto c = load_config(std::string(SEGMAP_SOURCE_DIR) + "/config/segmap64.toml");
  EXPECT_TRUE(c.ok()) << c.error();
  Config config = *c;
  config.front_end.description.model = std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn";
  return config;
}

TEST(RealEval, SharedSetsAreToldByTheirLayout) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti");
  SEGMAP_REQUIRE_SHARED("data/kitti_object_6frames");
  const struct {
    const char* dir;
    RealKind kind;
    size_t groups;
  } cases[] = {{"data/real_semantickitti/kitti08_revisit_000720_001500", RealKind::kRevisit, 2},
               {"data/real_semantickitti/kitti00_000000-000005", RealKind::kLabelled, 6},
               {"data/real_semantickitti/kitti00_far_pair_000088_000850", RealKind::kLabelled, 2},
               {"data/kitti_object_6frames", RealKind::kBoxes, 6},
               {"data/mulls_demo_16scans/demo_data/pcd", RealKind::kUnlabelled, 16}};
  for (const auto& c : cases) {
    auto set = read_real_set(shared_path(c.dir));
    ASSERT_TRUE(set.ok()) << set.error();
    EXPECT_EQ(set->kind, c.kind) << c.dir;
    EXPECT_EQ(set->groups.size(), c.groups) << c.dir;
  }
  // The revisit's passes are in one frame: b's pose is the refined truth of truth_a_T_b.txt.
  auto revisit = read_real_set(shared_path("data/real_semantickitti/kitti08_revisit_000720_001500"));
  auto truth = io::read_kitti_poses(shared_path("data/real_semantickitti/kitti08_revisit_000720_001500/truth_a_T_b.txt"));
  ASSERT_TRUE(truth.ok());
  const Eigen::Isometry3d a_T_b = revisit->groups[0].poses[0].inverse() * revisit->groups[1].poses[0];
  EXPECT_LT((a_T_b.matrix() - (*truth)[0].matrix()).norm(), 1e-6);
  // Frames 3-5 of 00 carry no labels: their points stay unlabelled.
  auto seq = read_real_set(shared_path("data/real_semantickitti/kitti00_000000-000005"));
  EXPECT_TRUE(seq->groups[2].scans[0].has_labels());
  EXPECT_FALSE(seq->groups[3].scans[0].has_labels());
  // The object frames' boxes label real points: 000003's car holds 680 without a
  // margin (../shared's SOURCE.md; OpenPCDet's crop: 677), more with the default's 0.1 m.
  const std::string objects = shared_path("data/kitti_object_6frames/training");
  auto frame3 = io::read_kitti_bin(objects + "/velodyne/000003.bin");
  ASSERT_TRUE(frame3.ok());
  auto labels = labels_from_boxes(*frame3, objects + "/label_2/000003.txt", objects + "/calib/000003.txt", 0.0);
  ASSERT_TRUE(labels.ok()) << labels.error();
  const auto cars = [](const std::vector<uint32_t>& l) {
    return std::count_if(l.begin(), l.end(), [](uint32_t x) { return io::semantic_class(x) == 10; });
  };
  EXPECT_NEAR(double(cars(*labels)), 680.0, 5.0);
  auto set = read_real_set(shared_path("data/kitti_object_6frames"));
  EXPECT_GT(cars(set->groups[3].scans[0].label), cars(*labels));
}

// The shipped model on the real scans, as `segmap eval-real --config
// config/segmap64.toml` reports it (models/MODEL_CARD.md): the figures with
// margins below what it measures, so that a model that does worse fails.
TEST(RealEval, ShippedModelOnTheRealScans) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti");
  SEGMAP_REQUIRE_SHARED("data/kitti_object_6frames");
  const Config config = shipped_config();
  kernels::Model m;
  std::string why;
  ASSERT_TRUE(kernels::load_model(config.front_end.description.model, &m, &why)) << why;
  const kernels::Network net(std::move(m));
  const std::string revisit = shared_path("data/real_semantickitti/kitti08_revisit_000720_001500");
  const std::string far = shared_path("data/real_semantickitti/kitti00_far_pair_000088_000850");
  auto ev = evaluate_real({revisit, shared_path("data/real_semantickitti/kitti00_000000-000005"), far,
                           shared_path("data/kitti_object_6frames")},
                          config, net);
  ASSERT_TRUE(ev.ok()) << ev.error();
  ASSERT_EQ(ev->sets.size(), 4u);
  const RealSetResult& r = ev->sets[0];
  ASSERT_EQ(r.kind, RealKind::kRevisit);
  auto retrieval = [&](const std::string& name) {
    for (size_t k = 0; k < ev->descriptors.size(); ++k)
      if (ev->descriptors[k].name == name) return r.retrieval[k];
    ADD_FAILURE() << "no descriptor " << name;
    return RevisitRetrieval{};
  };
  // Measured: 20 queries among 365 segments; one pass int8 top-1 0.45, top-5 0.70, AUC 0.943;
  // eight turns top-1 0.40, AUC 0.952; the eigen features top-1 0.05, AUC 0.838.
  const RevisitRetrieval one = retrieval("segmap_int8_t1"), eight = retrieval("segmap_int8_t8"),
                         eigen = retrieval("eigen");
  EXPECT_GE(one.queries, 15u);
  EXPECT_GE(one.database, 300u);
  EXPECT_GE(one.top1, 0.35);
  EXPECT_GE(one.top5, 0.6);
  EXPECT_GE(one.auc, 0.92);
  EXPECT_GE(eight.auc, 0.93);
  EXPECT_LE(eigen.top1, one.top1 - 0.2);
  EXPECT_LE(eigen.auc, one.auc - 0.05);
  // Semantics on the SemanticKITTI scans (measured: 197 segments, vehicles 0.61 recall,
  // buildings 0.81; 0.15 of the buildings and 0.09 of the others called vehicles).
  const SemanticsReport& sem = ev->semantickitti;
  EXPECT_GE(sem.scored(), 150u);
  EXPECT_GE(sem.confusion[dataset::kVehicle][0] + sem.confusion[dataset::kVehicle][1] +
                sem.confusion[dataset::kVehicle][2], 15u);
  EXPECT_GE(sem.recall(dataset::kVehicle), 0.5);
  EXPECT_GE(sem.recall(dataset::kBuilding), 0.7);
  EXPECT_LE(sem.called_vehicle(dataset::kBuilding), 0.25);
  EXPECT_LE(sem.called_vehicle(dataset::kOtherClass), 0.15);
  EXPECT_GE(sem.by_class.count(50), 1u);  // building
  EXPECT_GE(sem.by_class.count(70), 1u);  // vegetation
  // The revisit's later pass localizes on its earlier one with the shipped
  // configuration (measured 0.029 m, 0.39 deg, 8 pairs); the far pair never.
  size_t revisit_found = 0;
  for (const RealLocated& l : ev->localizations) {
    const bool in_far = l.source.rfind(far, 0) == 0 && l.target.rfind(far, 0) == 0;
    EXPECT_FALSE(in_far) << l.source << " localized on " << l.target;
    EXPECT_TRUE(l.same_set) << l.source << " localized on " << l.target << ": another place";
    if (!l.truth_known) continue;
    ++revisit_found;
    EXPECT_TRUE(l.is_true);
    EXPECT_LT(l.translation_error_m, 0.1);
    EXPECT_LT(l.rotation_error_deg, 0.5);
    EXPECT_GE(l.pairs, 7u);
  }
  EXPECT_EQ(revisit_found, 1u);
}

}  // namespace
}  // namespace segmap::eval
