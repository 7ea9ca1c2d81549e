// Training data: observation sequences from a simulated world checked against
// the world's own geometry, the dataset file (round trip, damage refused),
// segmappy import, class split rules, correspondences and augmentation.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <numeric>
#include <random>
#include <set>

#include "core/common/files.hpp"
#include "segmap/format/envelope.hpp"
#include "core/description/preprocess.hpp"
#include "test_support.hpp"
#include "tools/dataset/augment.hpp"
#include "tools/dataset/dataset.hpp"
#include "sim_dataset.hpp"
#include "tools/sim/route.hpp"

namespace segmap::dataset {
namespace {

// loop:160 drives 128 m: a few hundred views of ~80 objects. Every test runs
// in its own process under ctest; the render is made once (sim_dataset.hpp).
const test::SimulatedDataset& simulated() {
  static const auto* s = new test::SimulatedDataset(test::simulate_dataset(160, 5, "dataset_sim", test::Render::kShared));
  return *s;
}

TEST(Dataset, ViewsCarryTheObjectTheirPointsLieOn) {
  const auto& s = simulated();
  const Dataset& d = s.data;
  ASSERT_GT(d.observations.size(), 200u);
  std::map<uint32_t, const sim::Object*> objects;
  for (const auto& o : s.world.objects) objects[o.id] = &o;
  size_t labelled = 0, on_surface = 0, points = 0, vehicles = 0;
  std::vector<sim::Primitive> parts;
  for (const auto& o : d.observations) {
    if (o.object == 0) continue;
    ++labelled;
    ASSERT_TRUE(objects.count(o.object)) << "object " << o.object << " is not in the world";
    const sim::Object& obj = *objects.at(o.object);
    EXPECT_EQ(o.semantic, semantic_of_kitti_class(obj.semantic)) << obj.kind;
    vehicles += o.semantic == kVehicle;
    sim::Placement at;
    if (!sim::placement_at(s.world, obj, o.time, &at)) continue;  // a moved car, seen before its change
    parts.clear();
    sim::place_parts(obj, at, &parts);
    for (const auto& p : o.points) {
      float best = 1e9f;
      for (const auto& prim : parts) best = std::min(best, std::abs(sim::signed_distance(prim, p)));
      on_surface += best < 0.15f;  // voxel centroids of 0.1 m voxels, 2 cm range noise
      ++points;
    }
  }
  const double fraction = double(on_surface) / double(points);
  std::cout << "[measured] " << d.observations.size() << " views, " << labelled << " with an object, " << vehicles
            << " vehicle views; " << fraction << " of their points within 0.15 m of that object's surface\n";
  EXPECT_GT(labelled, d.observations.size() / 2);
  EXPECT_GT(vehicles, 10u);
  EXPECT_GT(fraction, 0.9);
}

TEST(Dataset, SequencesAreContiguousAndGrow) {
  const Dataset& d = simulated().data;
  std::set<uint32_t> seen;
  for (const auto& [b, e] : sequence_ranges(d)) {
    EXPECT_TRUE(seen.insert(d.observations[b].sequence).second) << "sequence split in two";
    for (size_t i = b + 1; i < e; ++i) {
      EXPECT_GT(d.observations[i].view, d.observations[i - 1].view);
      EXPECT_GE(d.observations[i].time, d.observations[i - 1].time);
      EXPECT_GE(d.observations[i].points.size(), d.observations[i - 1].points.size());
    }
  }
}

TEST(Dataset, FileRoundTripAndDamageIsRefused) {
  const Dataset& d = simulated().data;
  const std::string dir = test::temp_dir("dataset_file");
  const std::string path = dir + "/a.ds";
  ASSERT_TRUE(save_dataset(d, path).ok());
  auto back = load_dataset(path);
  ASSERT_TRUE(back.ok()) << back.error();
  ASSERT_EQ(back->observations.size(), d.observations.size());
  EXPECT_EQ(back->sources, d.sources);
  for (size_t i = 0; i < d.observations.size(); i += 7) {
    const auto &a = d.observations[i], &b = back->observations[i];
    EXPECT_EQ(a.sequence, b.sequence);
    EXPECT_EQ(a.view, b.view);
    EXPECT_EQ(a.object, b.object);
    EXPECT_EQ(a.semantic, b.semantic);
    EXPECT_EQ(a.time, b.time);
    ASSERT_EQ(a.points.size(), b.points.size());
    EXPECT_EQ(a.points.back(), b.points.back());
  }
  std::string bytes = *read_file(path);
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x40;
  ASSERT_TRUE(write_file_atomically(dir + "/flipped.ds", flipped).ok());
  EXPECT_THAT(load_dataset(dir + "/flipped.ds").error(), ::testing::HasSubstr("checksum mismatch"));
  ASSERT_TRUE(write_file_atomically(dir + "/short.ds", bytes.substr(0, bytes.size() / 3)).ok());
  EXPECT_THAT(load_dataset(dir + "/short.ds").error(), ::testing::HasSubstr("short.ds"));
  ASSERT_TRUE(write_file_atomically(dir + "/magic.ds", "SEGMAPNN" + bytes.substr(8)).ok());
  EXPECT_THAT(load_dataset(dir + "/magic.ds").error(), ::testing::HasSubstr("bad magic at offset 0, \"SEGMAPDS\" expected"));
}

void write(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

TEST(Dataset, ImportsSegmappyDatabases) {
  const std::string dir = test::temp_dir("segmappy");
  // Segment 3 (two views), 4 (one view), 9 (one view), 12 (one view); the
  // first line is the header the reference's reader consumes.
  write(dir + "/segments_database.csv",
        "segment_id view x y z\n"
        "3 0 0 0 0 \n3 0 1 0 0 \n3 1 0 0 0 \n3 1 1 0 0 \n3 1 2 0 0 \n"
        "4 0 10 0 0 \n4 0 10 1 0 \n"
        "9 0 20 0 0 \n9 0 20 0 1 \n"
        "12 0 30 0 0 \n");
  write(dir + "/merge_events_database.csv", "1000 9 4\n");  // 9 was merged into 4
  write(dir + "/matches_database.csv", "1.200000000000000000e+01 3.000000000000000000e+00\n");  // 12 ~ 3
  write(dir + "/labels_database.csv", "3 2\n4 1\n9 1\n12 0\n");
  auto d = import_segmappy(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->observations.size(), 5u);
  const auto& o = d->observations;
  EXPECT_EQ(o[0].points.size(), 2u);
  EXPECT_EQ(o[1].points.size(), 3u);
  EXPECT_EQ(o[0].sequence, o[1].sequence);
  EXPECT_EQ(o[1].view, 1u);
  EXPECT_EQ(o[0].object, o[4].object);  // match group
  EXPECT_EQ(o[2].object, o[3].object);  // merge
  EXPECT_NE(o[0].object, o[2].object);
  EXPECT_EQ(o[0].semantic, kBuilding);
  EXPECT_EQ(o[2].semantic, kVehicle);
  EXPECT_TRUE(o[2].centroid.isApprox(Eigen::Vector3f(10, 0.5f, 0)));
  EXPECT_EQ(assign_classes(*d).count, 2);

  write(dir + "/segments_database.csv", "3 0 0 0 0\n4 0 1 1 1\n3 0 1 1 1\n");
  EXPECT_THAT(import_segmappy(dir).error(), ::testing::HasSubstr("appears twice"));
  write(dir + "/segments_database.csv", "3 0 0 0 0\n4 0 1 x 1\n");
  EXPECT_THAT(import_segmappy(dir).error(), ::testing::HasSubstr("segments_database.csv:2"));
  write(dir + "/segments_database.csv", "3 0 0 0 0\n");
  write(dir + "/labels_database.csv", "3 7\n");
  EXPECT_THAT(import_segmappy(dir).error(), ::testing::HasSubstr("labels_database.csv: label 7"));
}

// A random dataset: objects seen by several sequences of random lengths.
Dataset random_dataset(std::mt19937_64& rng) {
  Dataset d;
  d.sources = {"a", "b"};
  std::uniform_int_distribution<int> objects(1, 30), views(1, 6), pts(5, 50), run(0, 1);
  uint32_t seq = 0;
  const int n = std::uniform_int_distribution<int>(20, 200)(rng);
  for (int s = 0; s < n; ++s, ++seq) {
    const uint32_t obj = objects(rng) == 1 ? 0 : static_cast<uint32_t>(objects(rng));
    const int v = views(rng);
    const int r = run(rng);
    const double t0 = std::uniform_real_distribution<double>(0, 500)(rng);
    size_t size = pts(rng);
    for (int k = 0; k < v; ++k) {
      Observation o;
      o.sequence = seq;
      o.view = k;
      o.object = obj;
      o.run = static_cast<uint16_t>(r);
      o.time = t0 + k;
      size += pts(rng);
      o.points.assign(size, Eigen::Vector3f::Zero());
      d.observations.push_back(std::move(o));
    }
  }
  return d;
}

TEST(Dataset, SplitKeepsEachClassLargestSequenceInTraining) {
  std::mt19937_64 rng(3);
  size_t validation = 0, total = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const Dataset d = random_dataset(rng);
    const Classes c = assign_classes(d, 2);
    const Split s = split_by_sequence(d, c, 0.3, trial);
    std::set<size_t> train(s.train.begin(), s.train.end());
    std::set<uint32_t> train_seq, val_seq;
    for (size_t i : s.train) train_seq.insert(d.observations[i].sequence);
    for (size_t i : s.validation) {
      EXPECT_FALSE(train.count(i));
      val_seq.insert(d.observations[i].sequence);
    }
    for (uint32_t q : val_seq) EXPECT_FALSE(train_seq.count(q)) << "a sequence on both sides";
    // Every validation class is a training class, and its largest last view trains.
    std::map<int, size_t> largest_train, largest_all;
    for (const auto& [b, e] : sequence_ranges(d)) {
      const int cls = c.of_observation[e - 1];
      if (cls < 0) continue;
      largest_all[cls] = std::max(largest_all[cls], d.observations[e - 1].points.size());
      if (train.count(e - 1)) largest_train[cls] = std::max(largest_train[cls], d.observations[e - 1].points.size());
    }
    for (auto [cls, n] : largest_all) EXPECT_EQ(largest_train[cls], n);
    // Objects below the class size and object 0 are left out.
    for (size_t i = 0; i < d.observations.size(); ++i)
      if (d.observations[i].object == 0) { EXPECT_EQ(c.of_observation[i], -1); }
    EXPECT_EQ(s.train.size() + s.validation.size(),
              size_t(std::count_if(c.of_observation.begin(), c.of_observation.end(), [](int k) { return k >= 0; })));
    validation += val_seq.size();
    total += val_seq.size() + train_seq.size();
  }
  EXPECT_GT(validation, total / 10);
  EXPECT_LT(validation, total / 3);
}

// Sequences of objects 40 m apart; each sequence views its object's part at
// the object's place or at another up to 6 m off (another facade), its views
// growing out of points in a 2 m box, some off that box (clutter).
Dataset random_placed_dataset(std::mt19937_64& rng) {
  Dataset d = random_dataset(rng);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::bernoulli_distribution same_part(0.5), clutter(0.2);
  for (auto [b, e] : sequence_ranges(d)) {
    const uint32_t obj = d.observations[b].object;
    Eigen::Vector3f at(40.f * float(obj), 0.f, 0.f);
    if (!same_part(rng)) at += 3.f * Eigen::Vector3f(u(rng), u(rng), 0.3f * u(rng));
    std::vector<Eigen::Vector3f> pts;
    for (size_t i = b; i < e; ++i) {
      while (pts.size() < d.observations[i].points.size()) {
        const float spread = clutter(rng) ? 4.f : 1.f;
        pts.push_back(at + spread * Eigen::Vector3f(u(rng), u(rng), u(rng)));
      }
      d.observations[i].points = pts;
      d.observations[i].centroid = Eigen::Vector3f::Zero();
      for (const auto& p : pts) d.observations[i].centroid += p / float(pts.size());
    }
  }
  return d;
}

// Brute force: the fraction of a's points with a point of b within r.
double covered(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b, float r) {
  size_t n = 0;
  for (const auto& p : a)
    n += std::any_of(b.begin(), b.end(), [&](const Eigen::Vector3f& q) { return (p - q).squaredNorm() <= r * r; });
  return double(n) / double(a.size());
}

// The oracle of CorrespondenceParams: one object, last views near and overlapping.
bool overlapping(const Observation& la, const Observation& lb, const CorrespondenceParams& p) {
  if (la.object == 0 || la.object != lb.object) return false;
  if ((la.centroid - lb.centroid).norm() > p.max_centroid_distance_m) return false;
  const float r = float(p.overlap_radius_m);
  return p.min_overlap == 0 ||
         (covered(la.points, lb.points, r) >= p.min_overlap && covered(lb.points, la.points, r) >= p.min_overlap);
}

TEST(Dataset, CorrespondencesAreOtherPassesOfTheSameObjectWhereItLies) {
  std::mt19937_64 rng(4);
  size_t geometric = 0, same_object = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const Dataset d = random_placed_dataset(rng);
    const auto seqs = sequence_ranges(d);
    for (const CorrespondenceParams& params : {CorrespondenceParams{}, same_object_correspondence()}) {
      std::set<std::pair<size_t, size_t>> got;
      for (auto p : correspondences(d, params)) got.insert(p);
      for (size_t a = 0; a < seqs.size(); ++a)
        for (size_t b = a + 1; b < seqs.size(); ++b) {
          const auto &fa = d.observations[seqs[a].first], &la = d.observations[seqs[a].second - 1];
          const auto &fb = d.observations[seqs[b].first], &lb = d.observations[seqs[b].second - 1];
          const bool apart = fa.run != fb.run || la.time + 60 < fb.time || lb.time + 60 < fa.time;
          EXPECT_EQ(got.count({a, b}), size_t(apart && overlapping(la, lb, params)));
        }
      (params.min_overlap > 0 ? geometric : same_object) += got.size();
    }
  }
  // The geometric test removes some pairs of one object, not all.
  EXPECT_GT(geometric, same_object / 5);
  EXPECT_LT(geometric, same_object * 4 / 5);
}

TEST(Dataset, SegmentClassesJoinOverlappingSegmentsOfAnyPass) {
  std::mt19937_64 rng(6);
  for (int trial = 0; trial < 20; ++trial) {
    const Dataset d = random_placed_dataset(rng);
    const auto seqs = sequence_ranges(d);
    const Classes c = assign_classes(d, 2, ClassBy::segment);
    // Oracle: components of the overlap graph over sequences (any pass).
    std::vector<size_t> comp(seqs.size());
    std::iota(comp.begin(), comp.end(), size_t{0});
    for (bool changed = true; changed;) {
      changed = false;
      for (size_t a = 0; a < seqs.size(); ++a)
        for (size_t b = a + 1; b < seqs.size(); ++b)
          if (comp[a] != comp[b] && overlapping(d.observations[seqs[a].second - 1], d.observations[seqs[b].second - 1], {})) {
            comp[a] = comp[b] = std::min(comp[a], comp[b]);
            changed = true;
          }
    }
    std::map<size_t, size_t> views;
    for (size_t s = 0; s < seqs.size(); ++s) views[comp[s]] += seqs[s].second - seqs[s].first;
    std::map<size_t, int> class_of_comp;
    for (size_t s = 0; s < seqs.size(); ++s)
      for (size_t i = seqs[s].first; i < seqs[s].second; ++i) {
        if (views[comp[s]] < 2) { EXPECT_EQ(c.of_observation[i], -1); continue; }
        ASSERT_GE(c.of_observation[i], 0) << "a view of a segment of 2+ views, object 0 too";
        auto [it, fresh] = class_of_comp.try_emplace(comp[s], c.of_observation[i]);
        EXPECT_EQ(it->second, c.of_observation[i]) << "one component, two classes";
      }
    std::set<int> distinct;
    for (auto [k, cls] : class_of_comp) distinct.insert(cls);
    EXPECT_EQ(distinct.size(), class_of_comp.size()) << "two components, one class";
    EXPECT_EQ(c.count, int(class_of_comp.size()));
  }
}

TEST(Dataset, CorrespondenceParamsRejectNonsense) {
  std::string why;
  EXPECT_TRUE(CorrespondenceParams{}.IsValid(&why)) << why;
  EXPECT_TRUE(same_object_correspondence().IsValid(&why)) << why;
  CorrespondenceParams p;
  p.min_overlap = 1.5;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_NE(why.find("min_overlap"), std::string::npos);
  p = {};
  p.overlap_radius_m = 0;
  EXPECT_FALSE(p.IsValid(&why));
  p = {};
  p.max_centroid_distance_m = std::nan("");
  EXPECT_FALSE(p.IsValid(&why));
  ClassBy by;
  EXPECT_TRUE(parse_class_by("segment", &by));
  EXPECT_EQ(by, ClassBy::segment);
  EXPECT_FALSE(parse_class_by("objects", &by));
}

std::vector<Eigen::Vector3f> random_cloud(std::mt19937_64& rng) {
  std::normal_distribution<float> g(0.f, 1.f);
  std::uniform_real_distribution<float> u(0.2f, 3.f);
  const Eigen::Vector3f size(u(rng), u(rng), u(rng)), at(50 * g(rng), 50 * g(rng), g(rng));
  std::vector<Eigen::Vector3f> pts(std::uniform_int_distribution<int>(20, 3000)(rng));
  for (auto& p : pts) p = at + Eigen::Vector3f(g(rng), g(rng), g(rng)).cwiseProduct(size);
  return pts;
}

// ---------------------------------------------------------------- without labels

// The unlabelled build and the labelled one run the same front end on the same
// poses: the same views in the same order, so the classes found compare with
// the ground truth view by view.
struct Both {
  Dataset labelled, found;
  UnlabelledReport report;
};

Both build_both(const std::vector<std::string>& dirs, const FrontEndParams& fe, double min_purity = 0.8) {
  Both b;
  BuildParams labelled;
  labelled.front_end = fe;
  labelled.min_purity = min_purity;
  EXPECT_TRUE(build_from_folders(dirs, labelled, &b.labelled).ok());
  UnlabelledParams found;
  found.build.front_end = fe;
  Status s = build_unlabelled(dirs, {}, found, &b.found, &b.report);
  EXPECT_TRUE(s.ok()) << s.error();
  EXPECT_EQ(b.found.observations.size(), b.labelled.observations.size());
  for (size_t i = 0; i < std::min(b.found.observations.size(), b.labelled.observations.size()); ++i) {
    EXPECT_EQ(b.found.observations[i].sequence, b.labelled.observations[i].sequence) << i;
    EXPECT_EQ(b.found.observations[i].points.size(), b.labelled.observations[i].points.size()) << i;
    EXPECT_EQ(b.found.observations[i].semantic, kUnknownSemantic);
  }
  return b;
}

// Of the views in found classes that have a true object: the fraction whose
// object is their class's most common one.
double purity(const Both& b) {
  std::map<uint32_t, std::map<uint32_t, size_t>> objects_of_class;
  for (size_t i = 0; i < b.found.observations.size(); ++i) {
    const uint32_t cls = b.found.observations[i].object, obj = b.labelled.observations[i].object;
    if (cls != 0 && obj != 0) ++objects_of_class[cls][obj];
  }
  size_t agree = 0, all = 0;
  for (const auto& [cls, count] : objects_of_class) {
    size_t most = 0;
    for (auto [obj, n] : count) { most = std::max(most, n); all += n; }
    agree += most;
  }
  return all == 0 ? 0.0 : double(agree) / double(all);
}

// Two laps of a loop driven by two robots (one lap each): classes from merges
// and from overlap between the passes, checked against the simulator's objects.
TEST(Unlabelled, ClassesFoundWithoutLabelsAreTheSimulatedObjects) {
  auto route = sim::load_route("loop:120:2");
  ASSERT_TRUE(route.ok());
  const auto dirs = test::simulate_robots(*route, 9, 2, "unlabelled_laps");
  const Both b = build_both(dirs, FrontEndParams{});
  const double pure = purity(b);
  // True correspondences between the passes, and how many of them the found classes hold.
  const auto seqs = sequence_ranges(b.labelled);
  const auto truth = correspondences(b.labelled);
  size_t held = 0;
  for (auto [x, y] : truth)
    held += b.found.observations[seqs[x].first].object != 0 &&
            b.found.observations[seqs[x].first].object == b.found.observations[seqs[y].first].object;
  std::cout << "[measured] " << seqs.size() << " sequences, " << b.report.classes << " classes ("
            << b.report.classes_across_passes << " across passes; " << b.report.merges << " merges, " << b.report.overlaps
            << " overlaps); purity " << pure << "; " << held << " of " << truth.size()
            << " true correspondences between the passes in one class\n";
  EXPECT_GT(b.report.classes, 20u);
  EXPECT_GT(b.report.merges, 0u);
  EXPECT_GT(b.report.classes_across_passes, 5u);
  EXPECT_GE(pure, 0.95);
  ASSERT_GT(truth.size(), 5u);
  EXPECT_GE(double(held), 0.6 * double(truth.size()));
  // Unknown semantics survive the file (version 2).
  const std::string file = test::temp_dir("unlabelled_file") + "/found.segmapds";
  ASSERT_TRUE(save_dataset(b.found, file).ok());
  auto back = load_dataset(file);
  ASSERT_TRUE(back.ok()) << back.error();
  ASSERT_EQ(back->observations.size(), b.found.observations.size());
  EXPECT_EQ(back->observations.front().semantic, kUnknownSemantic);
  EXPECT_EQ(back->observations.back().object, b.found.observations.back().object);
  // Version 1 (before unknown semantics) still loads; unknown semantics in a version 1 file do not.
  const auto as_version_1 = [&](const Dataset& d) {
    EXPECT_TRUE(save_dataset(d, file).ok());
    std::string bytes = *read_file(file);
    const uint32_t one = 1;
    std::memcpy(bytes.data() + 8, &one, 4);
    bytes.resize(bytes.size() - 4);
    format::seal(&bytes);
    EXPECT_TRUE(write_file_atomically(file, bytes).ok());
    return load_dataset(file);
  };
  auto labelled_v1 = as_version_1(b.labelled);
  ASSERT_TRUE(labelled_v1.ok()) << labelled_v1.error();
  EXPECT_EQ(labelled_v1->observations.size(), b.labelled.observations.size());
  auto found_v1 = as_version_1(b.found);
  ASSERT_FALSE(found_v1.ok());
  EXPECT_THAT(found_v1.error(), testing::HasSubstr("semantic class 255"));
}

// The real revisit (KITTI 08, opposite directions, the refined relative pose):
// what the classes join across the two passes is one thing by SemanticKITTI's
// labels, its instance where it has one.
TEST(Unlabelled, RealRevisitJoinsTheSameInstancesAcrossOppositePasses) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti/kitti08_revisit_000720_001500");
  const std::string pair = test::shared_path("data/real_semantickitti/kitti08_revisit_000720_001500");
  FrontEndParams fe;
  fe.filter.decimate = false;  // one scan per pass: full density
  // A view's instance: the one most of its voxels carry.
  const Both b = build_both({pair + "/a", pair + "/b"}, fe, 0.51);
  std::map<uint32_t, std::vector<size_t>> members;
  for (size_t i = 0; i < b.found.observations.size(); ++i)
    if (b.found.observations[i].object != 0) members[b.found.observations[i].object].push_back(i);
  size_t across = 0, same_semantic = 0, instance_pairs = 0, same_instance = 0;
  for (const auto& [cls, list] : members) {
    std::set<uint16_t> runs;
    for (size_t i : list) runs.insert(b.found.observations[i].run);
    if (runs.size() < 2) continue;
    ++across;
    std::set<uint8_t> semantics;
    for (size_t i : list) semantics.insert(b.labelled.observations[i].semantic);
    same_semantic += semantics.size() == 1;
    for (size_t x = 0; x < list.size(); ++x)
      for (size_t y = x + 1; y < list.size(); ++y) {
        // Each folder is a world of its own to the labelled build: its ids carry the folder
        // in the high bits, SemanticKITTI's instance (one per sequence) in the low 16.
        uint32_t ox = b.labelled.observations[list[x]].object, oy = b.labelled.observations[list[y]].object;
        if (ox == 0 || oy == 0) continue;
        ox &= 0xFFFFu;
        oy &= 0xFFFFu;
        ++instance_pairs;
        same_instance += ox == oy;
      }
  }
  // Instances in both passes, and how many of them one class holds.
  size_t both = 0, joined = 0;
  for (size_t x = 0; x < b.labelled.observations.size(); ++x)
    for (size_t y = x + 1; y < b.labelled.observations.size(); ++y) {
      const Observation &lx = b.labelled.observations[x], &ly = b.labelled.observations[y];
      if (lx.run == ly.run || lx.object == 0 || ly.object == 0 || (lx.object & 0xFFFFu) != (ly.object & 0xFFFFu)) continue;
      ++both;
      joined += b.found.observations[x].object != 0 && b.found.observations[x].object == b.found.observations[y].object;
    }
  std::cout << "[measured] " << joined << " of " << both << " segment pairs of one instance on the two passes in one class\n";
  std::cout << "[measured] " << b.found.observations.size() << " segments in the two passes; " << across
            << " classes across them, " << same_semantic << " of one semantic class; " << same_instance << " of "
            << instance_pairs << " pairs of labelled instances the same instance\n";
  EXPECT_GE(across, 10u);
  EXPECT_GE(double(same_semantic), 0.9 * double(across));
  EXPECT_EQ(same_instance, instance_pairs);
  EXPECT_EQ(joined, both);
}

// Consecutive real scans (KITTI 00 frames 0-2 on their true poses): the
// classes of one pass are the segments the front end tracks and merges; by
// SemanticKITTI's labels each is one thing.
TEST(Unlabelled, RealConsecutiveScansGiveClassesOfOneThing) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti/kitti00_000000-000005");
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  namespace fs = std::filesystem;
  const std::string src = test::shared_path("data/real_semantickitti/kitti00_000000-000005");
  const std::string dir = test::temp_dir("unlabelled_kitti00");
  fs::create_directories(dir + "/velodyne");
  fs::create_directories(dir + "/labels");
  std::ifstream gt(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  std::string poses, line;
  for (int i = 0; i < 3 && std::getline(gt, line); ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "%06d", i);
    fs::create_symlink(src + "/velodyne/" + name + ".bin", dir + "/velodyne/" + name + ".bin");
    fs::create_symlink(src + "/labels/" + name + ".label", dir + "/labels/" + name + ".label");
    poses += line + "\n";
  }
  ASSERT_TRUE(write_file_atomically(dir + "/poses.txt", poses).ok());
  // camera 0 <- velodyne of sequences 00-02 (../shared/data/real_semantickitti/SOURCE.md)
  ASSERT_TRUE(write_file_atomically(dir + "/calib.txt",
                                    "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 "
                                    "-7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 "
                                    "9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01\n").ok());
  FrontEndParams fe;
  fe.filter.decimate = false;
  const Both b = build_both({dir}, fe, 0.51);
  std::map<uint32_t, std::set<uint8_t>> semantics;
  size_t views = 0;
  for (size_t i = 0; i < b.found.observations.size(); ++i) {
    if (b.found.observations[i].object == 0) continue;
    ++views;
    semantics[b.found.observations[i].object].insert(b.labelled.observations[i].semantic);
  }
  size_t one = 0;
  for (const auto& [cls, set] : semantics) one += set.size() == 1;
  const double pure = purity(b);
  std::cout << "[measured] " << b.found.observations.size() << " views, " << b.report.classes << " classes ("
            << b.report.merges << " merges), " << views << " views in them; " << one << " classes of one semantic class; "
            << "instance purity " << pure << "\n";
  // A segment that grows over a building and the bush before it changes its
  // majority class between views: the segmenter's doing, not the joining.
  EXPECT_GE(b.report.classes, 10u);
  EXPECT_GE(double(one), 0.9 * double(semantics.size()));
  EXPECT_GE(pure, 0.95);
}

TEST(Augment, PlaneSliceRemovesLessThanHalfOnOneSideOfAPlane) {
  std::mt19937_64 rng(5);
  int removed_some = 0;
  for (int trial = 0; trial < 300; ++trial) {
    auto pts = random_cloud(rng);
    const auto before = pts;
    remove_plane_slice(&pts, 0.5f, 8.f, rng);
    const double removed = 1.0 - double(pts.size()) / double(before.size());
    EXPECT_LT(removed, 0.5);
    removed_some += removed > 0;
    // What is kept is a subsequence of the input (order kept, nothing new).
    size_t j = 0;
    for (const auto& p : pts) {
      while (j < before.size() && before[j] != p) ++j;
      ASSERT_LT(j, before.size());
      ++j;
    }
  }
  EXPECT_GT(removed_some, 280);
}

TEST(Augment, PlainGridIsTheRuntimePreprocessingAndTurnsKeepHeight) {
  std::mt19937_64 rng(6);
  AugmentParams only_turn;
  only_turn.remove_random_max = 0.f;
  only_turn.remove_plane_max = 0.f;
  std::vector<Eigen::Vector3f> scratch;
  for (int trial = 0; trial < 100; ++trial) {
    const auto pts = random_cloud(rng);
    kernels::SegmentGrid plain, runtime, turned;
    make_grid(pts, AugmentParams{}, nullptr, &scratch, &plain);
    preprocess_segment(pts, &runtime);
    EXPECT_EQ(plain.occupancy, runtime.occupancy);
    EXPECT_EQ(plain.scale, runtime.scale);
    make_grid(pts, only_turn, &rng, &scratch, &turned);
    EXPECT_FLOAT_EQ(turned.scale[2], runtime.scale[2]);  // a turn about z keeps the height
    // ... and the footprint's diagonal bounds the turned extents.
    const float diag = std::hypot(runtime.scale[0], runtime.scale[1]);
    EXPECT_LE(std::hypot(turned.scale[0], turned.scale[1]), 1.5f * diag + 1e-3f);
    EXPECT_GT(turned.occupied, 0);
  }
  AugmentParams bad;
  bad.remove_plane_max = 1.5f;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_THAT(why, ::testing::HasSubstr("remove_plane_max"));
}

}  // namespace
}  // namespace segmap::dataset
