// Inference kernels: the model file, and every path against the dense
// reference on random weights, random grids and grids made from real scans.
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <set>
#include <thread>

#include "segmap/format/envelope.hpp"
#include "core/description/preprocess.hpp"
#include "core/io/pcd.hpp"
#include "core/description/turns.hpp"
#include "core/pipeline/batch.hpp"
#include "core/pipeline/front_end.hpp"
#include "segmap/kernels/inference.hpp"
#include "test_support.hpp"

namespace segmap::kernels {
namespace {

using ::testing::HasSubstr;

// max |a - b| <= tol * max |b|: relative to the output's scale.
void expect_close(const float* a, const float* b, size_t n, float tol, const std::string& what) {
  float worst = 0, scale = 0;
  for (size_t i = 0; i < n; ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(b[i]));
  }
  EXPECT_LE(worst, tol * std::max(scale, 1e-6f)) << what << " (scale " << scale << ")";
}

SegmentGrid random_grid(std::mt19937& rng, double fill) {
  SegmentGrid g;
  std::uniform_real_distribution<double> u(0, 1);
  // Occupied voxels clustered on a few random planes, like surfaces, plus noise.
  for (int x = 0; x < kGridX; ++x)
    for (int y = 0; y < kGridY; ++y)
      for (int z = 0; z < kGridZ; ++z) {
        const bool surface = std::abs(x - 16 + 0.3 * (y - 16)) < 1.0 && u(rng) < 0.8;
        if (surface || u(rng) < fill) g.occupancy[grid_index(x, y, z)] = 1;
      }
  for (int i = 0; i < kGridVoxels; ++i) g.occupied += g.occupancy[i];
  g.scale = {static_cast<float>(1 + 5 * u(rng)), static_cast<float>(1 + 3 * u(rng)), static_cast<float>(0.5 + 2 * u(rng))};
  return g;
}

class Kernels : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { net_ = new Network(random_model(42)); }
  static void TearDownTestSuite() { delete net_; }
  static Network* net_;
};
Network* Kernels::net_ = nullptr;

TEST_F(Kernels, EveryPathMatchesTheReferenceOnRandomGrids) {
  std::mt19937 rng(1);
  std::vector<SegmentGrid> grids;
  for (double fill : {0.0, 0.005, 0.03, 0.1}) grids.push_back(random_grid(rng, fill));
  SegmentGrid empty;
  grids.push_back(empty);
  SegmentGrid full;
  full.occupancy.fill(1);
  full.scale = {3, 3, 1};
  grids.push_back(full);
  const int D = net_->descriptor_size();
  std::vector<float> truth(grids.size() * D);
  for (size_t i = 0; i < grids.size(); ++i) reference_describe(net_->model(), grids[i], truth.data() + i * D);
  size_t nonzero = 0;
  for (float v : truth) nonzero += v != 0.f;
  ASSERT_GT(nonzero, truth.size() / 4) << "random weights gave a dead network: the test would prove nothing";
  for (Isa isa : supported_isas()) {
    Workspace ws(*net_, 4);  // smaller than the batch: exercises the batch loop
    std::vector<float> got(truth.size());
    net_->describe(isa, Precision::kFp32, grids.data(), static_cast<int>(grids.size()), got.data(), &ws);
    for (size_t i = 0; i < grids.size(); ++i)
      expect_close(got.data() + i * D, truth.data() + i * D, D, 1e-4f,
                   std::string(isa_name(isa)) + " grid " + std::to_string(i));
  }
}

TEST_F(Kernels, BackgroundIsTheEmptyGridsResponse) {
  // conv1 on an empty grid is ReLU(bias) everywhere; conv2's background differs at the borders.
  const auto& bg = net_->background();
  for (int c = 0; c < 32; ++c) EXPECT_EQ(bg.conv1[c], std::max(0.f, net_->model().conv1.b[c]));
  bool border_differs = false;
  for (int c = 0; c < 64; ++c) border_differs |= bg.conv2_pre[c] != bg.conv2_pre[((8 * 16 + 8) * 8 + 4) * 64 + c];
  EXPECT_TRUE(border_differs);
}

TEST_F(Kernels, DecodeAndClassifyMatchTheReference) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0, 1);
  const int D = net_->descriptor_size();
  std::vector<float> desc(2 * D);
  for (auto& v : desc) v = u(rng) < 0.4f ? 0.f : u(rng);
  std::vector<float> truth(2 * kGridVoxels);
  for (int i = 0; i < 2; ++i) reference_decode(net_->model(), desc.data() + i * D, truth.data() + i * kGridVoxels);
  for (Isa isa : supported_isas()) {
    Workspace ws(*net_, 1);
    std::vector<float> got(truth.size());
    net_->decode(isa, desc.data(), 2, got.data(), &ws);
    expect_close(got.data(), truth.data(), got.size(), 1e-4f, std::string("decode ") + isa_name(isa));
  }
  float ref[kSemanticClasses], got[kSemanticClasses];
  reference_classify(net_->model(), desc.data(), ref);
  net_->classify(desc.data(), 1, got);
  expect_close(got, ref, kSemanticClasses, 1e-6f, "classify");
}

TEST_F(Kernels, RealScanGridsMatchTheReferenceOnEveryPath) {
  const std::string dir = "data/mulls_demo_16scans/demo_data/pcd";
  SEGMAP_REQUIRE_SHARED(dir);
  FrontEnd fe(FrontEndParams{});
  std::vector<SegmentGrid> grids;
  for (int i = 0; i < 4 && grids.size() < 24; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "/%06d.pcd", i);
    auto scan = io::read_pcd(test::shared_path(dir) + name);
    ASSERT_TRUE(scan.ok()) << scan.error();
    for (const auto& d : fe.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()}).described)
      if (grids.size() < 24) grids.push_back(d.grid);
  }
  ASSERT_GE(grids.size(), 10u);
  double occupied = 0;
  for (const auto& g : grids) occupied += g.occupied;
  std::cout << "[measured] " << grids.size() << " real segment grids, mean occupancy "
            << occupied / grids.size() / kGridVoxels * 100 << " %\n";
  const int D = net_->descriptor_size();
  std::vector<float> truth(grids.size() * D);
  for (size_t i = 0; i < grids.size(); ++i) reference_describe(net_->model(), grids[i], truth.data() + i * D);
  for (Isa isa : supported_isas()) {
    Workspace ws(*net_, 32);
    std::vector<float> got(truth.size());
    net_->describe(isa, Precision::kFp32, grids.data(), static_cast<int>(grids.size()), got.data(), &ws);
    for (size_t i = 0; i < grids.size(); ++i)
      expect_close(got.data() + i * D, truth.data() + i * D, D, 1e-4f,
                   std::string(isa_name(isa)) + " real grid " + std::to_string(i));
  }
}

double cosine(const float* a, const float* b, int n) {
  double ab = 0, aa = 0, bb = 0;
  for (int i = 0; i < n; ++i) { ab += a[i] * b[i]; aa += a[i] * a[i]; bb += b[i] * b[i]; }
  return aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : (aa == bb ? 1.0 : 0.0);
}

std::vector<SegmentGrid> real_grids(size_t count) {
  std::vector<SegmentGrid> grids;
  const std::string dir = test::shared_path("data/mulls_demo_16scans/demo_data/pcd");
  FrontEnd fe(FrontEndParams{});
  for (int i = 0; i < 16 && grids.size() < count; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "/%06d.pcd", i);
    auto scan = io::read_pcd(dir + name);
    if (!scan) break;
    for (const auto& d : fe.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()}).described)
      if (grids.size() < count) grids.push_back(d.grid);
  }
  return grids;
}

TEST(KernelsInt8, PathsMatchTheInt8ReferenceAndTrackFp32OnRealGrids) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  const auto grids = real_grids(60);
  ASSERT_GE(grids.size(), 40u);
  // Calibrate on the first half, evaluate on the rest.
  const std::vector<SegmentGrid> calib(grids.begin(), grids.begin() + grids.size() / 2);
  const std::vector<SegmentGrid> eval(grids.begin() + grids.size() / 2, grids.end());
  Model m = random_model(42);
  quantize_model(&m, calib);
  const Network net(m);
  ASSERT_TRUE(net.has_int8());
  const int D = net.descriptor_size(), n = static_cast<int>(eval.size());
  std::vector<float> fp32(n * D), ref8(n * D);
  for (int i = 0; i < n; ++i) {
    reference_describe(m, eval[i], fp32.data() + i * D);
    reference_describe_int8(m, eval[i], ref8.data() + i * D);
  }
  for (Isa isa : supported_isas()) {
    Workspace ws(net, 8);
    std::vector<float> got(n * D);
    net.describe(isa, Precision::kInt8, eval.data(), n, got.data(), &ws);
    for (int i = 0; i < n; ++i)
      expect_close(got.data() + i * D, ref8.data() + i * D, D, 1e-4f,
                   std::string("int8 ") + isa_name(isa) + " grid " + std::to_string(i));
  }
  // int8 against fp32: direction of every descriptor, and who is whose nearest neighbour.
  double cos_sum = 0;
  for (int i = 0; i < n; ++i) cos_sum += cosine(ref8.data() + i * D, fp32.data() + i * D, D);
  auto nearest = [&](const std::vector<float>& d, int i) {
    int best = -1;
    double bd = INFINITY;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      double s = 0;
      for (int k = 0; k < D; ++k) s += std::pow(d[i * D + k] - d[j * D + k], 2);
      if (s < bd) { bd = s; best = j; }
    }
    return best;
  };
  int agree = 0;
  for (int i = 0; i < n; ++i) agree += nearest(ref8, i) == nearest(fp32, i);
  std::cout << "[measured] int8 vs fp32 on " << n << " real grids: mean cosine " << cos_sum / n
            << ", nearest-neighbour agreement " << agree << "/" << n << "\n";
  EXPECT_GE(cos_sum / n, 0.99);
  EXPECT_GE(agree, 0.95 * n);
}

// The int8 paths skip work by the background and read padded input maps: grids
// that touch every border and corner, the empty and the full grid, single
// voxels anywhere, and batches longer than the workspace must all agree with
// the dense int8 reference. Needs no ../shared.
TEST(KernelsInt8, PathsMatchTheInt8ReferenceOnBordersCornersAndBatches) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> ux(0, kGridX - 1), uy(0, kGridY - 1), uz(0, kGridZ - 1);
  std::vector<SegmentGrid> calib;
  for (double fill : {0.01, 0.03, 0.06, 0.1}) calib.push_back(random_grid(rng, fill));
  Model m = random_model(7);
  quantize_model(&m, calib);
  const Network net(m);
  std::vector<SegmentGrid> grids;
  grids.push_back(SegmentGrid{});
  SegmentGrid full;
  full.occupancy.fill(1);
  full.occupied = kGridVoxels;
  full.scale = {3, 3, 1};
  grids.push_back(full);
  SegmentGrid corners;  // the eight corners and the twelve edges' midpoints
  for (int x : {0, kGridX - 1})
    for (int y : {0, kGridY - 1})
      for (int z : {0, kGridZ - 1}) corners.occupancy[grid_index(x, y, z)] = 1;
  for (int a : {0, kGridX - 1})
    for (int b : {0, kGridZ - 1}) {
      corners.occupancy[grid_index(a, kGridY / 2, b)] = 1;
      corners.occupancy[grid_index(kGridX / 2, a, b)] = 1;
    }
  corners.scale = {1, 2, 3};
  grids.push_back(corners);
  for (int i = 0; i < 12; ++i) {  // one voxel, anywhere
    SegmentGrid g;
    g.occupancy[grid_index(ux(rng), uy(rng), uz(rng))] = 1;
    g.scale = {2, 2, 1};
    grids.push_back(g);
  }
  for (int i = 0; i < 12; ++i) grids.push_back(random_grid(rng, 0.002 * i));
  const int D = net.descriptor_size(), n = static_cast<int>(grids.size());
  std::vector<float> truth(n * D);
  for (int i = 0; i < n; ++i) reference_describe_int8(m, grids[i], truth.data() + i * D);
  size_t nonzero = 0;
  for (float v : truth) nonzero += v != 0.f;
  ASSERT_GT(nonzero, truth.size() / 4) << "random weights gave a dead network: the test would prove nothing";
  for (Isa isa : supported_isas()) {
    Workspace ws(net, 5);  // not a divisor of the batch
    std::vector<float> got(truth.size());
    net.describe(isa, Precision::kInt8, grids.data(), n, got.data(), &ws);
    for (int i = 0; i < n; ++i)
      expect_close(got.data() + i * D, truth.data() + i * D, D, 1e-4f,
                   std::string("int8 ") + isa_name(isa) + " grid " + std::to_string(i));
    // The workspace's maps are restored: the same batch again gives the same answer.
    std::vector<float> again(truth.size());
    net.describe(isa, Precision::kInt8, grids.data(), n, again.data(), &ws);
    EXPECT_EQ(again, got) << isa_name(isa);
  }
}

// The shipped, trained model has other sparsity than random weights (its
// empty-grid conv1 response is almost all zero): every path against the dense
// references on real grids, fp32 and int8, and int8 against fp32.
TEST(KernelsTrained, EveryPathMatchesTheReferencesOnRealGridsWithTheShippedModel) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  Model m;
  std::string why;
  ASSERT_TRUE(load_model(std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn", &m, &why)) << why;
  ASSERT_TRUE(m.has_int8);
  const Network net(m);
  const auto grids = real_grids(40);
  ASSERT_GE(grids.size(), 30u);
  const int D = net.descriptor_size(), n = static_cast<int>(grids.size());
  std::vector<float> fp32(n * D), ref8(n * D);
  for (int i = 0; i < n; ++i) {
    reference_describe(m, grids[i], fp32.data() + i * D);
    reference_describe_int8(m, grids[i], ref8.data() + i * D);
  }
  for (Isa isa : supported_isas()) {
    Workspace ws(net, 16);
    std::vector<float> got(n * D), got8(n * D);
    net.describe(isa, Precision::kFp32, grids.data(), n, got.data(), &ws);
    net.describe(isa, Precision::kInt8, grids.data(), n, got8.data(), &ws);
    for (int i = 0; i < n; ++i) {
      expect_close(got.data() + i * D, fp32.data() + i * D, D, 1e-4f, std::string("fp32 ") + isa_name(isa) + " grid " + std::to_string(i));
      expect_close(got8.data() + i * D, ref8.data() + i * D, D, 1e-4f, std::string("int8 ") + isa_name(isa) + " grid " + std::to_string(i));
    }
  }
  double cos_sum = 0;
  for (int i = 0; i < n; ++i) cos_sum += cosine(ref8.data() + i * D, fp32.data() + i * D, D);
  std::cout << "[measured] shipped model, int8 vs fp32 on " << n << " real grids: mean cosine " << cos_sum / n << "\n";
  EXPECT_GE(cos_sum / n, 0.99);
}

// A const Network is shared by threads, each with its own Workspace: the same
// answers as one thread alone, bit for bit, on every path and both precisions.
// description.turns on real scans: the front end hands over each view's grids
// at turns 1 … turns-1, the same as preprocessing its points turned so, and
// the batch's descriptor is the mean of the network's descriptors of the
// view's turns, each described alone; turns = 1 and the eigen descriptor turn
// nothing.
TEST(KernelsTurns, BatchDescriptorIsTheMeanOverTheViewsTurnsOnRealScans) {
  const std::string dir = "data/mulls_demo_16scans/demo_data/pcd";
  SEGMAP_REQUIRE_SHARED(dir);
  const Network net(random_model(21, 16));
  Isa isa;
  std::string why;
  ASSERT_TRUE(select_isa(&isa, &why)) << why;
  Workspace ws(net, 32);
  for (int turns : {1, 2, 3, 8}) {
    for (auto kind : {DescriptionParams::Descriptor::kEigen, DescriptionParams::Descriptor::kCnn}) {
      FrontEndParams p;
      p.description.descriptor = kind;
      p.description.turns = turns;
      FrontEnd fe(p);
      size_t views = 0;
      for (int scan_index = 0; scan_index < 2; ++scan_index) {
        char name[32];
        std::snprintf(name, sizeof name, "/%06d.pcd", scan_index);
        auto scan = io::read_pcd(test::shared_path(dir) + name);
        ASSERT_TRUE(scan.ok()) << scan.error();
        const StampedPose pose{0.1 * scan_index, Eigen::Isometry3d::Identity()};
        const FrameResult r = fe.process(*scan, pose);
        const bool cnn = kind == DescriptionParams::Descriptor::kCnn;
        Describer d;
        if (cnn) {
          d.network = &net;
          d.isa = isa;
          d.workspace = &ws;
        }
        SegmentBatch batch;
        make_batch(r, fe, 0, pose, d, &batch);
        ASSERT_EQ(batch.described.size(), r.described.size());
        for (size_t i = 0; i < r.described.size(); ++i) {
          const DescribedView& v = r.described[i];
          ASSERT_EQ(v.turned.size(), cnn ? static_cast<size_t>(turns - 1) : 0u) << turns;
          if (!cnn) continue;
          const auto& points = fe.history().find(v.id)->views[v.view_index].points;
          std::vector<float> want(16, 0.f), one(16), as_aligned(16);
          for (int k = 0; k < turns; ++k) {
            SegmentGrid g;
            preprocess_segment(points, &g, turn_angle(k, turns));
            const SegmentGrid& handed = k == 0 ? v.grid : v.turned[static_cast<size_t>(k - 1)];
            ASSERT_EQ(g.occupancy, handed.occupancy) << "turn " << k << " of " << turns;
            ASSERT_EQ(g.scale, handed.scale);
            net.describe(isa, Precision::kFp32, &g, 1, one.data(), &ws);
            for (int j = 0; j < 16; ++j) want[j] += one[j] / static_cast<float>(turns);
            if (k == 0) as_aligned = one;
          }
          const SegmentObservation& o = batch.described[i];
          const std::string what = "view " + std::to_string(i) + " of " + std::to_string(turns) + " turns";
          expect_close(o.descriptor.data(), want.data(), 16, 1e-5f, what);
          // The decoder's and the semantics head's input: the view as aligned.
          if (turns == 1) {
            EXPECT_TRUE(o.aligned_descriptor.empty()) << what;
          } else {
            ASSERT_EQ(o.aligned_descriptor.size(), 16u) << what;
            expect_close(o.aligned_descriptor.data(), as_aligned.data(), 16, 1e-5f, what + ", as aligned");
          }
          float logits[kSemanticClasses];
          net.classify(as_aligned.data(), 1, logits);
          EXPECT_EQ(o.semantic, static_cast<int>(std::max_element(logits, logits + kSemanticClasses) - logits)) << what;
          ++views;
        }
      }
      if (kind == DescriptionParams::Descriptor::kCnn) {
        EXPECT_GE(views, 10u);
      }
    }
  }
}

TEST(KernelsThreads, ConstNetworkSharedByThreadsWithOwnWorkspaces) {
  std::mt19937 rng(21);
  std::vector<SegmentGrid> grids;
  for (int i = 0; i < 12; ++i) grids.push_back(random_grid(rng, 0.004 * i));
  Model m = random_model(9);
  quantize_model(&m, std::vector<SegmentGrid>(grids.begin(), grids.begin() + 4));
  const Network net(m);
  const int D = net.descriptor_size(), n = static_cast<int>(grids.size());
  for (Isa isa : supported_isas())
    for (Precision p : {Precision::kFp32, Precision::kInt8}) {
      Workspace ws(net, 3);
      std::vector<float> alone(n * D);
      net.describe(isa, p, grids.data(), n, alone.data(), &ws);
      std::vector<std::vector<float>> got(4, std::vector<float>(n * D));
      std::vector<std::thread> threads;
      for (int t = 0; t < 4; ++t)
        threads.emplace_back([&, t] {
          Workspace own(net, 1 + t);
          for (int r = 0; r < 3; ++r) net.describe(isa, p, grids.data(), n, got[t].data(), &own);
        });
      for (auto& th : threads) th.join();
      for (int t = 0; t < 4; ++t) EXPECT_EQ(got[t], alone) << isa_name(isa) << " thread " << t;
    }
}

TEST(KernelIsa, EnvironmentForcesAPathOrSaysWhy) {
  Isa isa;
  std::string error;
  ::setenv("SEGMAP_ISA", "scalar", 1);
  ASSERT_TRUE(select_isa(&isa, &error)) << error;
  EXPECT_EQ(isa, Isa::kScalar);
  ::setenv("SEGMAP_ISA", "sse9", 1);
  EXPECT_FALSE(select_isa(&isa, &error));
  EXPECT_THAT(error, HasSubstr("SEGMAP_ISA=sse9: unknown"));
  ::unsetenv("SEGMAP_ISA");
  ASSERT_TRUE(select_isa(&isa, &error));
  EXPECT_EQ(isa, supported_isas().back());
}

std::vector<float> reference_descriptors(const Model& m, const std::vector<SegmentGrid>& grids) {
  std::vector<float> d(grids.size() * m.descriptor_size);
  for (size_t i = 0; i < grids.size(); ++i) reference_describe(m, grids[i], d.data() + i * m.descriptor_size);
  return d;
}

std::vector<float> unstandardized(const Model& m, std::vector<float> d) {
  for (size_t i = 0; i < d.size(); ++i) {
    const size_t k = i % static_cast<size_t>(m.descriptor_size);
    d[i] = d[i] * m.descriptor_scale[k] + m.descriptor_mean[k];
  }
  return d;
}

TEST(KernelsStandardized, DescriptorsStandardisedOnTheViewsAndHeadsUnchangedOnRandomModels) {
  // Both spreads: over all views (no classes) and within 6 classes of 4 views.
  for (bool within : {false, true})
  for (auto [seed, D] : {std::pair{5, 16}, {6, 32}, {7, 64}}) {
    SCOPED_TRACE("seed " + std::to_string(seed) + ", descriptor " + std::to_string(D) + (within ? ", within classes" : ""));
    std::mt19937 rng(seed);
    std::vector<SegmentGrid> views, unseen;
    std::vector<int> classes;
    for (int i = 0; i < 24; ++i) views.push_back(random_grid(rng, 0.002 * (i % 8)));
    if (within)
      for (int i = 0; i < 24; ++i) classes.push_back(i / 4);
    for (int i = 0; i < 4; ++i) unseen.push_back(random_grid(rng, 0.01 * i));
    Model raw = random_model(seed, D);
    quantize_model(&raw, views);
    Model m = raw;
    std::string error;
    ASSERT_TRUE(standardize_descriptor(&m, views, classes, &error)) << error;
    ASSERT_EQ(m.descriptor_mean.size(), static_cast<size_t>(D));

    // On its own views: mean 0, spread 1 (the spread standardised by) for
    // every value that moves (a value that does not keeps its floor: spread 0
    // stays 0).
    const std::vector<float> raw_views = reference_descriptors(raw, views), views_d = reference_descriptors(m, views);
    std::vector<double> raw_mean, raw_spread, mean, spread;
    test::moments(raw_views, D, &raw_mean, &raw_spread);
    test::moments(views_d, D, &mean, &spread);
    if (within) {
      test::within_spread(raw_views, classes, D, &raw_spread);
      test::within_spread(views_d, classes, D, &spread);
    }
    double typical = 0;
    for (double v : raw_spread) typical += v / D;
    int moving = 0;
    for (int k = 0; k < D; ++k) {
      EXPECT_NEAR(mean[k], 0.0, 1e-3 * std::max(1.0, spread[k])) << "value " << k;
      if (raw_spread[k] >= 1e-2 * typical) {
        EXPECT_NEAR(spread[k], 1.0, 1e-3) << "value " << k;
        ++moving;
      }
    }
    EXPECT_GT(moving, D / 2);

    // Every path (fp32 and int8) computes what the references do, and the
    // semantics head and the decoder answer the standardised descriptor as
    // they answered the raw one.
    const Network net(m);
    std::vector<SegmentGrid> all = views;
    all.insert(all.end(), unseen.begin(), unseen.end());
    const std::vector<float> truth = reference_descriptors(m, all), raw_all = reference_descriptors(raw, all);
    std::vector<float> truth8(truth.size());
    for (size_t i = 0; i < all.size(); ++i) reference_describe_int8(m, all[i], truth8.data() + i * D);
    for (Isa isa : supported_isas()) {
      Workspace ws(net, 8);
      std::vector<float> got(truth.size()), got8(truth.size());
      net.describe(isa, Precision::kFp32, all.data(), static_cast<int>(all.size()), got.data(), &ws);
      net.describe(isa, Precision::kInt8, all.data(), static_cast<int>(all.size()), got8.data(), &ws);
      // Compared in the raw descriptor's units: standardising magnifies the
      // paths' rounding in a value of small spread by design.
      expect_close(unstandardized(m, got).data(), unstandardized(m, truth).data(), got.size(), 1e-4f,
                   std::string("fp32 ") + isa_name(isa));
      expect_close(unstandardized(m, got8).data(), unstandardized(m, truth8).data(), got8.size(), 1e-4f,
                   std::string("int8 ") + isa_name(isa));
    }
    for (size_t i = 0; i < all.size(); ++i) {
      float want[kSemanticClasses], got[kSemanticClasses];
      reference_classify(raw, raw_all.data() + i * D, want);
      reference_classify(m, truth.data() + i * D, got);
      expect_close(got, want, kSemanticClasses, 1e-4f, "classify " + std::to_string(i));
    }
    std::vector<float> want(kGridVoxels), got(kGridVoxels);
    for (size_t i : {size_t{0}, all.size() - 1}) {
      reference_decode(raw, raw_all.data() + i * D, want.data());
      reference_decode(m, truth.data() + i * D, got.data());
      expect_close(got.data(), want.data(), kGridVoxels, 1e-4f, "decode " + std::to_string(i));
    }

    // Standardised again on the same views it composes to (almost) itself.
    Model twice = m;
    ASSERT_TRUE(standardize_descriptor(&twice, views, classes, &error)) << error;
    const std::vector<float> again = reference_descriptors(twice, all);
    expect_close(again.data(), truth.data(), again.size(), 1e-3f, "standardised twice");
    reference_decode(twice, again.data() + (all.size() - 1) * D, got.data());
    expect_close(got.data(), want.data(), kGridVoxels, 1e-3f, "decode after twice");
  }
}

// The spread within classes on many random tables: as the independent
// computation says, blind to where each class lies (a shift of a class's rows
// changes nothing), deaf to rows without a class, and near the noise it was
// drawn with.
TEST(KernelsStandardized, WithinClassSpreadOnRandomTables) {
  std::mt19937 rng(21);
  for (int trial = 0; trial < 40; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const int D = 1 + static_cast<int>(rng() % 12), C = 1 + static_cast<int>(rng() % 30);
    const size_t n = 2 + rng() % 3000;
    std::vector<double> noise(D);
    for (auto& s : noise) s = std::uniform_real_distribution<double>(0.1, 3.0)(rng);
    std::vector<std::vector<double>> centre(C, std::vector<double>(D));
    for (auto& c : centre)
      for (auto& v : c) v = std::uniform_real_distribution<double>(-50, 50)(rng);
    std::vector<int> classes(n);
    std::vector<float> d(n * D);
    size_t with_class = 0;
    for (size_t i = 0; i < n; ++i) {
      classes[i] = static_cast<int>(rng() % (C + 1)) - 1;  // -1: none
      with_class += classes[i] >= 0;
      for (int k = 0; k < D; ++k)
        d[i * D + k] = static_cast<float>((classes[i] >= 0 ? centre[classes[i]][k] : 1e3) +
                                          std::normal_distribution<double>(0, noise[k])(rng));
    }
    std::vector<double> got, want;
    const size_t dof = within_class_spread(d.data(), classes.data(), n, D, &got);
    std::set<int> used(classes.begin(), classes.end());
    used.erase(-1);
    if (with_class <= used.size()) {  // every class of one row: nothing to measure
      EXPECT_EQ(dof, 0u);
      continue;
    }
    EXPECT_EQ(dof, with_class - used.size());
    test::within_spread(d, classes, D, &want);
    for (int k = 0; k < D; ++k) EXPECT_NEAR(got[k], want[k], 1e-4 * want[k]) << "value " << k;
    // Every class's rows shifted far: the same spread.
    std::vector<float> shifted = d;
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < D; ++k)
        if (classes[i] >= 0) shifted[i * D + k] += static_cast<float>(100.0 * (classes[i] % 7) - 300.0 * k);
    std::vector<double> again;
    within_class_spread(shifted.data(), classes.data(), n, D, &again);
    for (int k = 0; k < D; ++k) EXPECT_NEAR(again[k], got[k], 1e-3 * got[k] + 1e-4) << "value " << k;
    if (dof >= 1000) {
      for (int k = 0; k < D; ++k) EXPECT_NEAR(got[k], noise[k], 0.1 * noise[k]) << "value " << k;
    }
  }
}

TEST(KernelsStandardized, FileKeepsItAndRefusesABrokenOne) {
  const auto dir = test::temp_dir("model_std");
  std::mt19937 rng(11);
  std::vector<SegmentGrid> views;
  for (int i = 0; i < 6; ++i) views.push_back(random_grid(rng, 0.01 * i));
  Model m = random_model(12, 16);
  std::string error;
  EXPECT_FALSE(standardize_descriptor(&m, {views[0]}, {}, &error));
  EXPECT_THAT(error, HasSubstr("at least 2 views, got 1"));
  EXPECT_FALSE(standardize_descriptor(&m, views, {0, 0, 1}, &error));
  EXPECT_THAT(error, HasSubstr("one class per view: 6 views, 3 classes"));
  EXPECT_FALSE(standardize_descriptor(&m, views, {0, 1, 2, -1, -1, 3}, &error));
  EXPECT_THAT(error, HasSubstr("a class with at least 2 of the 6 views"));
  EXPECT_TRUE(m.descriptor_mean.empty());
  ASSERT_TRUE(standardize_descriptor(&m, views, {}, &error)) << error;
  ASSERT_TRUE(save_model(m, dir + "/s.bin", &error)) << error;
  Model back;
  ASSERT_TRUE(load_model(dir + "/s.bin", &back, &error)) << error;
  EXPECT_EQ(back.descriptor_mean, m.descriptor_mean);
  EXPECT_EQ(back.descriptor_scale, m.descriptor_scale);
  EXPECT_EQ(back.sem1.w, m.sem1.w);
  Model bad = m;
  bad.descriptor_scale[3] = 0.f;
  EXPECT_FALSE(save_model(bad, dir + "/bad.bin", &error));
  EXPECT_THAT(error, HasSubstr("enc.descriptor.scale: every scale must be positive and finite"));
  bad = m;
  bad.descriptor_mean.pop_back();
  EXPECT_FALSE(save_model(bad, dir + "/bad.bin", &error));
  EXPECT_THAT(error, HasSubstr("enc.descriptor.mean: 15 values where the descriptor has 16"));
  // A file with one of the two tensors renamed: the other is named missing.
  std::string bytes;
  {
    std::ifstream in(dir + "/s.bin", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const size_t at = bytes.find("enc.descriptor.mean");
  ASSERT_NE(at, std::string::npos);
  bytes[at + 4] = 'D';
  const uint32_t c = segmap::format::crc32(bytes.data(), bytes.size() - 4);
  std::memcpy(bytes.data() + bytes.size() - 4, &c, 4);
  Model x;
  EXPECT_FALSE(parse_model(bytes, "s.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("s.bin: missing tensor enc.descriptor.mean"));
}

TEST(ModelFile, RoundTripAndEveryKindOfDamage) {
  const auto dir = test::temp_dir("model");
  const Model m = random_model(3, 32);
  std::string error;
  ASSERT_TRUE(save_model(m, dir + "/m.bin", &error)) << error;
  Model back;
  ASSERT_TRUE(load_model(dir + "/m.bin", &back, &error)) << error;
  EXPECT_EQ(back.descriptor_size, 32);
  EXPECT_EQ(back.dense1.w, m.dense1.w);
  EXPECT_EQ(back.deconv3.w, m.deconv3.w);

  std::string bytes;
  {
    std::ifstream in(dir + "/m.bin", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto reseal = [](std::string b) {  // recompute the checksum after an edit
    const uint32_t c = segmap::format::crc32(b.data(), b.size() - 4);
    std::memcpy(b.data() + b.size() - 4, &c, 4);
    return b;
  };
  Model x;
  EXPECT_FALSE(parse_model(bytes.substr(0, bytes.size() / 2), "m.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("checksum mismatch"));
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  EXPECT_FALSE(parse_model(flipped, "m.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("m.bin: checksum mismatch"));
  std::string magic = bytes;
  magic[0] = 'X';
  EXPECT_FALSE(parse_model(magic, "m.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("bad magic"));
  std::string version = bytes;
  version[8] = 9;
  EXPECT_FALSE(parse_model(reseal(version), "m.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("format version 9"));
  // Claim a conv1 bias of 31 values: the table no longer fits the architecture.
  std::string shape = bytes;
  const size_t at = shape.find("enc.conv1.b");
  ASSERT_NE(at, std::string::npos);
  const uint32_t dim = 31;
  std::memcpy(shape.data() + at + 11 + 2, &dim, 4);
  EXPECT_FALSE(parse_model(reseal(shape), "m.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("enc.conv1.b"));
  EXPECT_FALSE(load_model(dir + "/absent.bin", &x, &error));
  EXPECT_THAT(error, HasSubstr("absent.bin: cannot open"));
  // An int8 model keeps its int8 layers through the file.
  Model q = random_model(4, 32);
  std::mt19937 rng(9);
  std::vector<SegmentGrid> calib;
  for (int i = 0; i < 3; ++i) calib.push_back(random_grid(rng, 0.03));
  quantize_model(&q, calib);
  ASSERT_TRUE(save_model(q, dir + "/q.bin", &error)) << error;
  Model qb;
  ASSERT_TRUE(load_model(dir + "/q.bin", &qb, &error)) << error;
  EXPECT_TRUE(qb.has_int8);
  EXPECT_EQ(qb.q_dense1.w, q.q_dense1.w);
  EXPECT_EQ(qb.q_conv3.multiplier, q.q_conv3.multiplier);
  Model bad = m;
  bad.conv2.w.pop_back();
  EXPECT_FALSE(save_model(bad, dir + "/bad.bin", &error));
  EXPECT_THAT(error, HasSubstr("enc.conv2.w"));
}

}  // namespace
}  // namespace segmap::kernels
