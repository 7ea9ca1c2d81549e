// The shipped model (models/segmap64.segmapnn, made by scripts/train-model):
// it loads, and on a simulated world it has never seen (another seed, the
// built-in loop instead of the KITTI route) its descriptor retrieves the same
// objects on the second pass better than eigen features (and better still as
// the mean over turns), int8 agrees with fp32, and its semantics head and
// decoder do their jobs.
#include "core/description/preprocess.hpp"
#include "test_support.hpp"
#include "tools/eval/eval.hpp"
#include "sim_dataset.hpp"

namespace segmap {
namespace {

TEST(ShippedModel, RetrievesObjectsOfAnUnseenWorldBetterThanEigenFeatures) {
  kernels::Model model;
  std::string why;
  ASSERT_TRUE(kernels::load_model(std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn", &model, &why)) << why;
  ASSERT_EQ(model.descriptor_size, 64);
  ASSERT_TRUE(model.has_int8);
  const kernels::Network net(std::move(model));

  // loop:500 drives 1.25 laps: the last 100 scans pass the first ones again ~40 s later.
  const dataset::Dataset data = test::simulate_dataset(500, 77, "shipped_model").data;

  const eval::Inputs in = eval::network_inputs(data);
  dataset::CorrespondenceParams cp;
  cp.min_gap_s = 20.0;
  const auto corr = dataset::correspondences(data, cp);
  eval::RocParams rp;
  rp.negatives_per_positive = 200;
  const eval::Roc segmap = eval::roc(data, eval::describe(net, kernels::Precision::kFp32, in), corr, rp);
  const eval::Roc int8 = eval::roc(data, eval::describe(net, kernels::Precision::kInt8, in), corr, rp);
  const eval::Roc eigen = eval::roc(data, eval::eigen_descriptors(data), corr, rp);
  std::printf("[measured] unseen world: %zu views, %zu positive pairs; AUC segmap %.4f, int8 %.4f, eigen %.4f\n",
              data.observations.size(), segmap.positives, segmap.auc, int8.auc, eigen.auc);
  ASSERT_GT(segmap.positives, 100u);
  EXPECT_GT(segmap.auc, eigen.auc + 0.05);
  EXPECT_NEAR(int8.auc, segmap.auc, 0.005);
  // description.turns: the mean over 8 turns about z retrieves better than the
  // view as aligned (docs/training.md, "Turns").
  const eval::Roc turned = eval::roc(data, eval::describe(net, kernels::Precision::kFp32, in, data, 8), corr, rp);
  std::printf("[measured] unseen world: AUC segmap, mean over 8 turns %.4f (1 turn %.4f)\n", turned.auc, segmap.auc);
  EXPECT_GT(turned.auc, segmap.auc);

  // Semantics and reconstruction on views with a known object.
  const eval::Descriptors desc = eval::describe(net, kernels::Precision::kFp32, in);
  kernels::Workspace ws(net, 1);
  kernels::Isa isa;
  ASSERT_TRUE(kernels::select_isa(&isa, &why)) << why;
  size_t known = 0, right = 0, decoded_views = 0;
  double recon = 0;
  std::vector<float> prob(kernels::kGridVoxels);
  std::vector<Eigen::Vector3f> pts;
  for (size_t i = 0; i < data.observations.size(); ++i) {
    if (data.observations[i].object == 0) continue;
    float logits[3];
    net.classify(desc.row(i), 1, logits);
    ++known;
    right += static_cast<int>(std::max_element(logits, logits + 3) - logits) == data.observations[i].semantic;
    if (i % 10 != 0) continue;
    net.decode(isa, desc.row(i), 1, prob.data(), &ws);
    decoded_points(in.alignments[i], prob.data(), 0.75f, &pts);
    const float voxel = in.alignments[i].fit.cwiseQuotient(Eigen::Vector3f(31, 31, 15)).maxCoeff();
    recon += eval::reconstruction_score(data.observations[i].points, pts, voxel);
    ++decoded_views;
  }
  const double semantics = double(right) / double(known);
  recon /= double(decoded_views);
  std::printf("[measured] unseen world: semantics %.3f on %zu views, reconstruction %.3f on %zu views\n", semantics,
              known, recon, decoded_views);
  EXPECT_GT(semantics, 0.8);
  // The shipped decoder (refined on four worlds, gamma 0.95) reads 0.913
  // here; refined on two worlds at gamma 0.9 it read 0.893, the joint
  // decoder 0.849: a model shipped with a less refined decoder fails.
  EXPECT_GT(recon, 0.90);
}

}  // namespace
}  // namespace segmap
