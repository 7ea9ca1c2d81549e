// The trainer (built with libtorch only): the exported model file computes
// what the libtorch network computes (through the kernels' reference and
// optimised paths), training lowers the loss, and --resume continues a run.
#include <cmath>
#include <random>

#include <nlohmann/json.hpp>

#include "core/common/files.hpp"
#include "core/description/preprocess.hpp"
#include "core/description/turns.hpp"
#include "segmap/kernels/inference.hpp"
#include "test_support.hpp"
#include "tools/dataset/dataset.hpp"
#include "sim_dataset.hpp"
#include "tools/train/decoder.hpp"
#include "tools/train/export.hpp"
#include "tools/train/trainer.hpp"

namespace segmap::train {
namespace {

std::vector<kernels::SegmentGrid> random_grids(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  std::uniform_real_distribution<float> u(0.3f, 4.f);
  std::vector<kernels::SegmentGrid> grids(n);
  for (auto& grid : grids) {
    const Eigen::Vector3f size(u(rng), u(rng), 0.5f * u(rng));
    std::vector<Eigen::Vector3f> pts(std::uniform_int_distribution<int>(50, 2000)(rng));
    for (auto& p : pts) p = Eigen::Vector3f(g(rng), g(rng), g(rng)).cwiseProduct(size);
    preprocess_segment(pts, &grid);
  }
  return grids;
}

float max_abs(const float* a, size_t n) {
  float m = 0.f;
  for (size_t i = 0; i < n; ++i) m = std::max(m, std::abs(a[i]));
  return m;
}

// The network's input for kernel grids: occupancy N x 1 x X x Y x Z, scales N x 3.
std::pair<torch::Tensor, torch::Tensor> network_input(const std::vector<kernels::SegmentGrid>& grids) {
  const auto n = static_cast<int64_t>(grids.size());
  auto x = torch::zeros({n, 1, kernels::kGridX, kernels::kGridY, kernels::kGridZ});
  auto s = torch::zeros({n, 3});
  for (int64_t k = 0; k < n; ++k) {
    for (int v = 0; v < kernels::kGridVoxels; ++v) x.data_ptr<float>()[k * kernels::kGridVoxels + v] = grids[k].occupancy[v];
    for (int a = 0; a < 3; ++a) s.data_ptr<float>()[k * 3 + a] = grids[k].scale[a];
  }
  return {x, s};
}

TEST(Train, ExportedModelComputesWhatTheTorchNetworkComputes) {
  torch::manual_seed(3);
  SegMapNet net(64, 10);
  SemanticsNet sem(64);
  {
    // Batch-norm statistics far from the identity, so that folding matters.
    torch::NoGradGuard no_grad;
    net->bn_dense1->running_mean.uniform_(0.0, 0.3);
    net->bn_dense1->running_var.uniform_(0.2, 3.0);
    net->bn_dense1->weight.uniform_(0.5, 2.0);
    net->bn_dense1->bias.uniform_(-0.2, 0.2);
  }
  net->eval();
  sem->eval();
  const kernels::Model model = to_model(*net, sem.get());
  std::string why;
  ASSERT_TRUE(kernels::validate(model, &why)) << why;
  const auto grids = random_grids(6, 9);

  torch::NoGradGuard no_grad;
  const auto [x, s] = network_input(grids);
  const auto desc = net->encode(x, s).contiguous();
  const auto recon = torch::sigmoid(net->decode_logits(desc)).contiguous();
  const auto logits = sem->forward(desc).contiguous();

  kernels::Network network(model);
  kernels::Isa best;
  ASSERT_TRUE(kernels::select_isa(&best, &why)) << why;
  kernels::Workspace ws(network, 8);
  std::vector<float> fast(6 * 64);
  network.describe(best, kernels::Precision::kFp32, grids.data(), 6, fast.data(), &ws);
  int nonzero = 0;
  for (int k = 0; k < 6; ++k) {
    const float* t = desc.data_ptr<float>() + k * 64;
    std::vector<float> ref(64), dec(kernels::kGridVoxels), lg(3);
    kernels::reference_describe(model, grids[k], ref.data());
    const float tol = 1e-4f * std::max(1.f, max_abs(t, 64));
    for (int i = 0; i < 64; ++i) {
      EXPECT_NEAR(ref[i], t[i], tol) << "segment " << k << " value " << i;
      EXPECT_NEAR(fast[k * 64 + i], t[i], tol) << "segment " << k << " value " << i << " on " << kernels::isa_name(best);
      nonzero += t[i] > 0.f;
    }
    kernels::reference_decode(model, t, dec.data());
    const float* r = recon.data_ptr<float>() + k * kernels::kGridVoxels;
    for (int v = 0; v < kernels::kGridVoxels; v += 13) ASSERT_NEAR(dec[v], r[v], 1e-4f) << "voxel " << v;
    kernels::reference_classify(model, t, lg.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(lg[c], logits.data_ptr<float>()[k * 3 + c], 1e-4f * std::max(1.f, std::abs(lg[c])));
  }
  EXPECT_GT(nonzero, 6 * 10) << "a descriptor of zeros compares nothing";
}

// The decoder's transposed convolutions are computed another way than
// libtorch's ConvTranspose3d (tools/train/net.cpp): on random shapes, inputs
// and weights, values and both gradients must be what ConvTranspose3d gives.
TEST(Train, DecoderConvolutionsComputeWhatConvTranspose3dComputes) {
  namespace F = torch::nn::functional;
  using torch::indexing::None;
  using torch::indexing::Slice;
  torch::manual_seed(11);
  std::mt19937 rng(5);
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); };
  auto close = [](const torch::Tensor& a, const torch::Tensor& b, const char* what, int trial) {
    const double scale = std::max(1e-6, b.abs().max().item<double>());
    EXPECT_LT((a - b).abs().max().item<double>(), 1e-5 * scale) << what << ", trial " << trial;
  };
  for (int trial = 0; trial < 24; ++trial) {
    const bool stride2 = trial % 2 == 0;
    const int64_t n = pick(1, 3), c_in = pick(1, 9), c_out = stride2 ? pick(1, 7) : 1;
    // The one-channel layer takes its input as parities: even sizes.
    const int64_t X = pick(1, 9) * (stride2 ? 1 : 2), Y = pick(1, 9) * (stride2 ? 1 : 2), Z = pick(1, 6) * (stride2 ? 1 : 2);
    auto x = torch::randn({n, c_in, X, Y, Z}).requires_grad_(true);
    auto w = torch::randn({c_in, c_out, 3, 3, 3}).requires_grad_(true);
    auto head = torch::randn(stride2 ? std::vector<int64_t>{n, c_out, 2 * X, 2 * Y, 2 * Z} : std::vector<int64_t>{n, 1, X, Y, Z});
    Parities parities;
    for (int p = 0; p < 8; ++p)
      parities[p] = x.index({Slice(), Slice(), Slice((p >> 2) & 1, None, 2), Slice((p >> 1) & 1, None, 2), Slice(p & 1, None, 2)});
    torch::Tensor ours = stride2 ? transposed_conv_stride2(x, w) : transposed_conv_to_one(parities, w);
    torch::Tensor ref = stride2 ? F::conv_transpose3d(x, w, F::ConvTranspose3dFuncOptions().stride(2))
                                      .index({Slice(), Slice(), Slice(0, 2 * X), Slice(0, 2 * Y), Slice(0, 2 * Z)})
                                : F::conv_transpose3d(x, w, F::ConvTranspose3dFuncOptions().padding(1));
    ASSERT_EQ(ours.sizes(), ref.sizes()) << "trial " << trial;
    close(ours, ref, "output", trial);
    const auto g_ours = torch::autograd::grad({(ours * head).sum()}, {x, w});
    const auto g_ref = torch::autograd::grad({(ref * head).sum()}, {x, w});
    close(g_ours[0], g_ref[0], "input gradient", trial);
    close(g_ours[1], g_ref[1], "weight gradient", trial);
  }
}

// A small simulated dataset: loop:120 (96 m), a few hundred views.
const dataset::Dataset& small_dataset() {
  static const auto* d = new test::SimulatedDataset(test::simulate_dataset(120, sim::WorldParams{}.seed, "train_sim"));
  return d->data;
}

// The views of the first 1/fraction of a dataset's sequences.
dataset::Dataset first_sequences(const dataset::Dataset& data, uint32_t fraction) {
  dataset::Dataset part;
  part.sources = data.sources;
  uint32_t sequences = 0;
  for (const auto& o : data.observations) sequences = std::max(sequences, o.sequence + 1);
  for (const auto& o : data.observations)
    if (o.sequence < sequences / fraction) part.observations.push_back(o);
  return part;
}

TEST(Train, LearnsAndResumes) {
  const auto& data = small_dataset();
  ASSERT_GT(data.observations.size(), 200u);
  TrainParams p;
  p.batch = 32;
  p.calibration_samples = 20;
  const std::string dir = test::temp_dir("train_run");
  // One epoch, then --resume to two: the first epoch is kept as it was, and
  // the second learns on (every epoch costs minutes on 2 cores, so the run
  // that is resumed is also the one that has to learn).
  p.epochs = 1;
  p.semantics_epochs = 1;
  auto first = train(data, p, dir + "/resumed", false, {});
  ASSERT_TRUE(first.ok()) << first.error();
  p.epochs = 2;
  p.semantics_epochs = 20;
  // The resumed run reports only its own steps, with the time they leave.
  std::vector<Progress> reported;
  auto resumed = train(data, p, dir + "/resumed", true, [&](const Progress& g) {
    if (g.phase == "train") reported.push_back(g);
  });
  ASSERT_TRUE(resumed.ok()) << resumed.error();
  ASSERT_FALSE(reported.empty());
  ASSERT_EQ(reported.size(), reported.back().steps);
  for (const Progress& g : reported) {
    EXPECT_EQ(g.epoch, 2);
    if (g.step < g.steps) {
      EXPECT_GT(g.seconds_left, 0) << "step " << g.step;
    }
  }
  EXPECT_EQ(reported.back().seconds_left, 0);
  ASSERT_EQ(resumed->epochs.size(), 2u);
  EXPECT_EQ(resumed->epochs[0].loss, first->epochs[0].loss);
  EXPECT_EQ(resumed->epochs[0].seconds, first->epochs[0].seconds);
  std::cout << "[measured] " << resumed->classes << " classes, " << resumed->train_observations
            << " training views; loss " << resumed->epochs[0].loss << " -> " << resumed->epochs[1].loss
            << ", validation Lr " << resumed->epochs[0].val_lr << " -> " << resumed->epochs[1].val_lr << "; semantics "
            << resumed->semantics_train_accuracy << "\n";
  EXPECT_LT(resumed->epochs[1].loss, resumed->epochs[0].loss);
  EXPECT_LT(resumed->epochs[1].val_lr, resumed->epochs[0].val_lr);
  kernels::Model m;
  std::string why;
  ASSERT_TRUE(kernels::load_model(dir + "/resumed/model.segmapnn", &m, &why)) << why;
  EXPECT_TRUE(m.has_int8);
  // Exported with its descriptor standardised on the training views: mean 0
  // there and spread 1 within the training classes, value by value (those
  // that move at all).
  {
    const std::vector<size_t> spread_views = dataset::spread_views(data, static_cast<size_t>(p.standardization_views));
    const auto views = dataset::spread_grids(data, spread_views);
    const dataset::Classes all = dataset::assign_classes(data, p.min_class_size, p.class_by);
    std::vector<int> classes;
    for (size_t i : spread_views) classes.push_back(all.of_observation[i]);
    ASSERT_EQ(m.descriptor_mean.size(), 64u);
    const kernels::Network net(m);
    kernels::Workspace ws(net, 32);
    std::vector<float> d(views.size() * 64);
    net.describe(kernels::Isa::kScalar, kernels::Precision::kFp32, views.data(), static_cast<int>(views.size()), d.data(), &ws);
    std::vector<double> mean, spread;
    test::moments(d, 64, &mean, &spread);
    test::within_spread(d, classes, 64, &spread);
    int standardised = 0;
    for (int k = 0; k < 64; ++k) {
      EXPECT_NEAR(mean[k], 0.0, 1e-3) << "value " << k;
      standardised += std::abs(spread[k] - 1.0) < 1e-3;
    }
    EXPECT_GT(standardised, 32);
  }
  // The semantics head does at least as well as always answering the most common class.
  size_t count[3] = {0, 0, 0}, labelled = 0;
  for (const auto& o : data.observations)
    if (o.object != 0) { ++count[o.semantic]; ++labelled; }
  const double majority = double(*std::max_element(count, count + 3)) / double(labelled);
  EXPECT_GE(resumed->semantics_train_accuracy, majority - 0.02);

  // Resuming with another shape or schedule is refused before any step.
  p.epochs = 3;
  p.learning_rate = 1e-3;
  auto faster = train(data, p, dir + "/resumed", true, {});
  ASSERT_FALSE(faster.ok());
  EXPECT_THAT(faster.error(), ::testing::HasSubstr("checkpoint trained at learning rate 0.000100"));
  p.learning_rate = 1e-4;
  p.descriptor_size = 32;
  auto other = train(data, p, dir + "/resumed", true, {});
  ASSERT_FALSE(other.ok());
  EXPECT_THAT(other.error(), ::testing::HasSubstr("checkpoint of another run"));
  p.descriptor_size = 64;
  p.class_by = dataset::ClassBy::segment;
  auto segments = train(data, p, dir + "/resumed", true, {});
  ASSERT_FALSE(segments.ok());
  EXPECT_THAT(segments.error(), ::testing::HasSubstr("classes by object; this run asks for classes by segment"));
  p.class_by = dataset::ClassBy::object;
  p.schedule = TrainParams::Schedule::cosine;
  auto cosine_on_constant = train(data, p, dir + "/resumed", true, {});
  ASSERT_FALSE(cosine_on_constant.ok());
  EXPECT_THAT(cosine_on_constant.error(), ::testing::HasSubstr("constant rate schedule; this run asks for cosine"));

  // A cosine run is drawn over its epochs: lengthening it on resume is
  // refused. Any cosine checkpoint shows it: a quarter of the sequences.
  const dataset::Dataset quarter = first_sequences(data, 4);
  p.epochs = 1;
  p.semantics_epochs = 1;
  p.decoder.epochs = 1;  // and the decoder refined at the end of the run, logged with it
  auto cosine = train(quarter, p, dir + "/cosine", false, {});
  ASSERT_TRUE(cosine.ok()) << cosine.error();
  ASSERT_EQ(cosine->decoder.epochs.size(), 1u);
  // The exported decoder on the kernels' standardised descriptors computes
  // what the trained network computed on the same validation views.
  EXPECT_NEAR(cosine->decoder.start_val_lr, cosine->epochs[0].val_lr, 1e-3 * cosine->epochs[0].val_lr);
  auto log = read_file(dir + "/cosine/train.json");
  ASSERT_TRUE(log.ok()) << log.error();
  const auto train_json = nlohmann::json::parse(*log);
  ASSERT_TRUE(train_json.contains("decoder"));
  EXPECT_EQ(train_json.at("decoder").at("epochs").size(), 1u);
  EXPECT_NEAR(train_json.at("decoder").at("start_val_lr").get<double>(), cosine->decoder.start_val_lr,
              1e-6 * std::abs(cosine->decoder.start_val_lr));
  p.decoder.epochs = 0;
  p.epochs = 2;
  auto longer = train(quarter, p, dir + "/cosine", true, {});
  ASSERT_FALSE(longer.ok());
  EXPECT_THAT(longer.error(), ::testing::HasSubstr("spans 1 epochs"));
}

// A model's decoder goes into the network and back unchanged, bit for bit.
TEST(Train, DecoderImportIsTheInverseOfItsExport) {
  for (int descriptor : {16, 64, 128}) {
    const kernels::Model m = kernels::random_model(40 + descriptor, descriptor);
    SegMapNet net(descriptor, 0);
    import_decoder(m, net.get());
    kernels::Model back;
    export_decoder(*net, &back);
    EXPECT_EQ(back.dec_dense.w, m.dec_dense.w) << descriptor;
    EXPECT_EQ(back.dec_dense.b, m.dec_dense.b) << descriptor;
    EXPECT_EQ(back.deconv1.w, m.deconv1.w) << descriptor;
    EXPECT_EQ(back.deconv2.w, m.deconv2.w) << descriptor;
    EXPECT_EQ(back.deconv3.w, m.deconv3.w) << descriptor;
    EXPECT_EQ(back.deconv3.cin, m.deconv3.cin);
    EXPECT_EQ(back.deconv3.cout, m.deconv3.cout);
  }
}

// A model file read back into the networks (segmap train --from) computes what
// the file computes: the descriptor (the file's standardisation applied to the
// network's raw one), its decoding and its semantics. The shipped model:
// batch norm folded, standardised, with int8 layers.
TEST(Train, ImportedModelComputesWhatTheModelFileComputes) {
  kernels::Model model;
  std::string why;
  ASSERT_TRUE(kernels::load_model(std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn", &model, &why)) << why;
  ASSERT_FALSE(model.descriptor_mean.empty()) << "the shipped model is standardised";
  SegMapNet net(64, 10);
  SemanticsNet sem(64);
  ASSERT_TRUE(import_model(model, net.get(), sem.get(), &why)) << why;
  net->eval();
  sem->eval();
  const auto grids = random_grids(6, 21);
  torch::NoGradGuard no_grad;
  const auto [x, s] = network_input(grids);
  const auto raw = net->encode(x, s).contiguous();
  const auto recon = torch::sigmoid(net->decode_logits(raw)).contiguous();
  const auto logits = sem->forward(raw).contiguous();
  for (int k = 0; k < 6; ++k) {
    std::vector<float> want(64), got(raw.data_ptr<float>() + k * 64, raw.data_ptr<float>() + (k + 1) * 64);
    kernels::reference_describe(model, grids[k], want.data());
    kernels::standardize(model, got.data(), 1);
    for (int i = 0; i < 64; ++i) EXPECT_NEAR(got[i], want[i], 1e-3f * std::max(1.f, std::abs(want[i]))) << k << " " << i;
    std::vector<float> dec(kernels::kGridVoxels), lg(3);
    kernels::reference_decode(model, want.data(), dec.data());
    const float* r = recon.data_ptr<float>() + k * kernels::kGridVoxels;
    for (int v = 0; v < kernels::kGridVoxels; v += 13) ASSERT_NEAR(dec[v], r[v], 1e-3f) << "voxel " << v;
    kernels::reference_classify(model, want.data(), lg.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(lg[c], logits.data_ptr<float>()[k * 3 + c], 1e-3f * std::max(1.f, std::abs(lg[c])));
  }
  SegMapNet other(32, 10);
  EXPECT_FALSE(import_model(model, other.get(), sem.get(), &why));
  EXPECT_THAT(why, ::testing::HasSubstr("descriptor has 64 values, the network's 32"));
}

// Fine-tuning: trained from the shipped model, the first epoch already
// decodes (validation L_r) far better than the same epoch from random weights.
TEST(Train, FineTuningStartsFromTheModelFile) {
  const dataset::Dataset data = first_sequences(small_dataset(), 4);
  const std::string dir = test::temp_dir("fine_tune");
  TrainParams p;
  p.epochs = 1;
  p.semantics_epochs = 0;
  p.decoder.epochs = 0;
  auto scratch = train(data, p, dir + "/scratch", false, {});
  ASSERT_TRUE(scratch.ok()) << scratch.error();
  p.from_model = std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn";
  auto tuned = train(data, p, dir + "/tuned", false, {});
  ASSERT_TRUE(tuned.ok()) << tuned.error();
  const double from_scratch = scratch->epochs.at(0).val_lr, from_model = tuned->epochs.at(0).val_lr;
  std::cout << "[measured] validation L_r after one epoch: " << from_scratch << " from random weights, " << from_model
            << " from the shipped model\n";
  EXPECT_LT(from_model, 0.7 * from_scratch);
  auto log = read_file(dir + "/tuned/train.json");
  ASSERT_TRUE(log.ok());
  EXPECT_EQ(nlohmann::json::parse(*log).at("from_model"), p.from_model);
  p.from_model = dir + "/none.segmapnn";
  auto missing = train(data, p, dir + "/missing", false, {});
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.error(), ::testing::HasSubstr("none.segmapnn"));
}

// Distillation: the teacher's one pass of a plain view differs from its own
// mean over 8 turns by some amount (in its standardised descriptor); a
// student fine-tuned with the distillation term gives one pass nearer that
// mean on views it never trained on. A resume with another distillation is
// refused, and so is distillation without a teacher.
TEST(Train, DistillationBringsOnePassTowardsTheTeachersMeanOverTurns) {
  const dataset::Dataset data = first_sequences(small_dataset(), 2);
  const std::string dir = test::temp_dir("distill");
  const std::string shipped = std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn";
  TrainParams p;
  p.epochs = 3;
  p.semantics_epochs = 0;
  p.learning_rate = 3e-4;
  p.from_model = shipped;
  p.distill_weight = 20;
  p.distill_turns = 8;
  // The validation views, as train() draws them: the teacher's one pass against its mean over 8 turns.
  const auto classes = dataset::assign_classes(data, p.min_class_size, p.class_by);
  const auto split = dataset::split_by_sequence(data, classes, p.validation_fraction, p.seed);
  ASSERT_GE(split.validation.size(), 20u);
  kernels::Model teacher;
  std::string why;
  ASSERT_TRUE(kernels::load_model(shipped, &teacher, &why)) << why;
  const kernels::Network net(teacher);
  kernels::Workspace ws(net, 64);
  double before = 0;
  for (size_t i : split.validation) {
    std::vector<kernels::SegmentGrid> grid(1), turned;
    preprocess_segment(data.observations[i].points, &grid[0]);
    append_turned_grids(data.observations[i].points, 8, &turned);
    std::vector<float> one(64), mean(64);
    net.describe(kernels::Isa::kScalar, kernels::Precision::kFp32, grid.data(), 1, one.data(), &ws);
    describe_turn_mean(net, kernels::Isa::kScalar, kernels::Precision::kFp32, grid.data(), turned.data(), 1, 8, mean.data(), &ws);
    for (int j = 0; j < 64; ++j) before += double(one[j] - mean[j]) * double(one[j] - mean[j]) / 64.0;
  }
  before /= double(split.validation.size());
  auto tuned = train(data, p, dir + "/tuned", false, {});
  ASSERT_TRUE(tuned.ok()) << tuned.error();
  const double after = tuned->epochs.back().val_ld;
  std::cout << "[measured] one pass vs the teacher's mean over 8 turns (standardised, mean square): teacher " << before
            << ", distilled student " << after << " (" << split.validation.size() << " validation views)\n";
  EXPECT_GT(before, 0.0);
  EXPECT_LT(after, 0.92 * before);
  EXPECT_GT(tuned->epochs.front().ld, 0.0);
  auto log = read_file(dir + "/tuned/train.json");
  ASSERT_TRUE(log.ok());
  const auto j = nlohmann::json::parse(*log);
  EXPECT_EQ(j.at("distill").at("turns"), 8);
  EXPECT_EQ(j.at("distill").at("from"), shipped);
  EXPECT_NEAR(j.at("epochs").back().at("val_ld").get<double>(), after, 1e-5 * after);  // the log keeps 6 digits
  // Resumed with another weight: refused, naming both.
  TrainParams other = p;
  other.epochs = 4;
  other.distill_weight = 5;
  auto resumed = train(data, other, dir + "/tuned", true, {});
  ASSERT_FALSE(resumed.ok());
  EXPECT_THAT(resumed.error(), ::testing::HasSubstr("distillation weight 20"));
  TrainParams orphan = p;
  orphan.from_model.clear();
  auto none = train(data, orphan, dir + "/orphan", false, {});
  ASSERT_FALSE(none.ok());
  EXPECT_THAT(none.error(), ::testing::HasSubstr("needs a teacher"));
}

// The refinement tests' training and validation views: object classes, 30 % validation.
dataset::Split refinement_split(const dataset::Dataset& data) {
  return dataset::split_by_sequence(data, dataset::assign_classes(data, 2, dataset::ClassBy::object), 0.3, 1);
}

// The views' grids and their decoder probabilities, described and decoded by
// the kernels as the product does (plain views, fp32).
struct Decoded {
  std::vector<kernels::SegmentGrid> grids;
  std::vector<float> probabilities;  // grids.size() x kGridVoxels
};
Decoded decode_views(const kernels::Model& model, const dataset::Dataset& data, const std::vector<size_t>& views) {
  const kernels::Network net(model);
  kernels::Workspace ws(net, 32);
  Decoded out;
  out.grids.resize(views.size());
  std::vector<Eigen::Vector3f> scratch;
  for (size_t k = 0; k < views.size(); ++k)
    dataset::make_grid(data.observations[views[k]].points, {}, nullptr, &scratch, &out.grids[k]);
  const int n = static_cast<int>(views.size());
  std::vector<float> d(size_t(n) * model.descriptor_size);
  out.probabilities.resize(size_t(n) * kernels::kGridVoxels);
  net.describe(kernels::Isa::kScalar, kernels::Precision::kFp32, out.grids.data(), n, d.data(), &ws);
  net.decode(kernels::Isa::kScalar, d.data(), n, out.probabilities.data(), &ws);
  return out;
}

// Refining the decoder trains it on the descriptor as the kernels compute it
// and leaves everything else of the model as it was: the same descriptors,
// the same semantics; the validation L_r falls, and the decoder that ships
// decodes (through the kernels) what the trained network decodes.
TEST(Train, DecoderRefinementLowersLrAndLeavesTheDescriptorAlone) {
  const auto& data = small_dataset();
  kernels::Model model = kernels::random_model(7);
  const kernels::Model before = model;
  const dataset::Split split = refinement_split(data);
  ASSERT_GT(split.validation.size(), 20u);
  DecoderParams p;
  p.epochs = 2;
  p.batch = 32;
  p.learning_rate = 1e-3;
  std::vector<DecoderProgress> reported;
  auto r = refine_decoder(data, split.train, split.validation, &model, p,
                          [&](const DecoderProgress& g) { reported.push_back(g); });
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->epochs.size(), 2u);
  ASSERT_EQ(reported.size(), 2 * (split.train.size() / 32));
  std::cout << "[measured] decoder validation Lr " << r->start_val_lr << " -> " << r->epochs[0].val_lr << " -> "
            << r->epochs[1].val_lr << "\n";
  EXPECT_LT(r->epochs[1].val_lr, 0.7 * r->start_val_lr) << "a random decoder is far from the views";
  EXPECT_LT(r->epochs[1].lr, r->epochs[0].lr);
  EXPECT_GT(r->epochs[0].rate, r->epochs[1].rate) << "the cosine falls";
  std::string why;
  ASSERT_TRUE(kernels::validate(model, &why)) << why;
  EXPECT_NE(model.dec_dense.w, before.dec_dense.w);
  EXPECT_NE(model.deconv3.w, before.deconv3.w);
  // Nothing but the decoder moved.
  EXPECT_EQ(model.conv1.w, before.conv1.w);
  EXPECT_EQ(model.conv2.w, before.conv2.w);
  EXPECT_EQ(model.conv3.w, before.conv3.w);
  EXPECT_EQ(model.dense1.w, before.dense1.w);
  EXPECT_EQ(model.dense2.w, before.dense2.w);
  EXPECT_EQ(model.dense2.b, before.dense2.b);
  EXPECT_EQ(model.sem1.w, before.sem1.w);
  EXPECT_EQ(model.sem2.b, before.sem2.b);
  EXPECT_EQ(model.descriptor_mean, before.descriptor_mean);
  EXPECT_EQ(model.descriptor_scale, before.descriptor_scale);

  // The kept decoder through the kernels has the validation L_r the log gives.
  const Decoded dec = decode_views(model, data, split.validation);
  double lr = 0;
  for (size_t k = 0; k < dec.grids.size(); ++k)
    for (int v = 0; v < kernels::kGridVoxels; ++v) {
      const double t = dec.grids[k].occupancy[v];
      const double q = std::clamp<double>(dec.probabilities[k * kernels::kGridVoxels + v], 1e-7, 1 - 1e-7);
      lr -= p.gamma * t * std::log(q) + (1 - p.gamma) * (1 - t) * std::log(1 - q);
    }
  lr /= double(dec.grids.size()) * kernels::kGridVoxels;
  double best = r->start_val_lr;
  for (const auto& e : r->epochs) best = std::min(best, e.val_lr);
  EXPECT_NEAR(lr, best, 1e-3 * best);
}

// gamma weighs the occupied voxels against the empty ones: from the same
// start and views, a larger one leaves more voxels above the reference's
// threshold, covering more of the occupied ones and inventing more.
TEST(Train, AHigherDecoderGammaDecodesMoreOfTheViews) {
  const auto& data = small_dataset();
  const dataset::Split split = refinement_split(data);
  struct Count {
    size_t kept = 0, occupied_kept = 0;
  };
  auto refined = [&](double gamma) {
    kernels::Model model = kernels::random_model(7);
    DecoderParams p;
    p.epochs = 2;
    p.batch = 32;
    p.learning_rate = 1e-3;
    p.gamma = gamma;
    auto r = refine_decoder(data, split.train, split.validation, &model, p, {});
    EXPECT_TRUE(r.ok()) << r.error();
    const Decoded dec = decode_views(model, data, split.validation);
    Count c;
    for (size_t k = 0; k < dec.grids.size(); ++k)
      for (int v = 0; v < kernels::kGridVoxels; ++v)
        if (dec.probabilities[k * kernels::kGridVoxels + v] >= 0.75f) {
          ++c.kept;
          c.occupied_kept += dec.grids[k].occupancy[v] != 0;
        }
    return c;
  };
  const Count low = refined(0.8), high = refined(0.97);
  std::cout << "[measured] voxels >= 0.75 on the validation views: gamma 0.8 " << low.kept << " (" << low.occupied_kept
            << " occupied), gamma 0.97 " << high.kept << " (" << high.occupied_kept << ")\n";
  EXPECT_GT(high.occupied_kept, low.occupied_kept);
  EXPECT_GT(high.kept - high.occupied_kept, low.kept - low.occupied_kept);
}

// The refinement of a model file: the same split as the training, the model
// and its log written; a model that is not there is named.
TEST(Train, RefinesTheDecoderOfAModelFile) {
  const dataset::Dataset data = first_sequences(small_dataset(), 4);
  const std::string dir = test::temp_dir("refine_decoder");
  std::string why;
  ASSERT_TRUE(kernels::save_model(kernels::random_model(8), dir + "/in.segmapnn", &why)) << why;
  TrainParams p;
  p.decoder.epochs = 1;
  p.decoder.batch = 32;
  p.decoder.augment = true;  // the other way to draw the views (the test above: plain)
  auto r = refine_model_decoder(data, p, dir + "/in.segmapnn", dir + "/out", {});
  ASSERT_TRUE(r.ok()) << r.error();
  kernels::Model m;
  ASSERT_TRUE(kernels::load_model(dir + "/out/model.segmapnn", &m, &why)) << why;
  auto text = read_file(dir + "/out/decoder.json");
  ASSERT_TRUE(text.ok()) << text.error();
  const auto log = nlohmann::json::parse(*text).at("decoder");
  EXPECT_TRUE(log.at("start_val_lr").is_number());
  ASSERT_EQ(log.at("epochs").size(), static_cast<size_t>(p.decoder.epochs));
  EXPECT_TRUE(log.at("epochs").at(0).at("val_lr").is_number());
  EXPECT_EQ(log.at("augment"), true);
  auto missing = refine_model_decoder(data, p, dir + "/none.segmapnn", dir + "/out2", {});
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.error(), ::testing::HasSubstr("none.segmapnn"));
  p.decoder.epochs = 0;
  auto nothing = refine_model_decoder(data, p, dir + "/in.segmapnn", dir + "/out3", {});
  ASSERT_FALSE(nothing.ok());
  EXPECT_THAT(nothing.error(), ::testing::HasSubstr("decoder epochs >= 1"));
}

// The semantics head of a model file trained alone: it learns the classes
// from the model's own descriptors, what the file then computes through the
// kernels agrees with the report, and nothing but the head moved.
TEST(Train, SemanticsHeadOfAModelFileLearnsTheClassesAndNothingElseMoves) {
  const auto& data = small_dataset();
  const std::string dir = test::temp_dir("refine_semantics");
  const std::string shipped = SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn";
  kernels::Model before;
  std::string why;
  ASSERT_TRUE(kernels::load_model(shipped, &before, &why)) << why;
  TrainParams p;
  p.semantics_epochs = 20;
  p.learning_rate = 1e-3;
  auto r = refine_model_semantics(data, p, shipped, dir + "/out", {});
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_GT(r->validation, 50u);
  // Better than always calling the most common class of the validation views.
  size_t most = 0, all = 0;
  for (const auto& row : r->validation_confusion) {
    size_t n = 0;
    for (uint64_t c : row) n += c;
    most = std::max(most, n);
    all += n;
  }
  ASSERT_EQ(all, r->validation);
  std::cout << "[measured] semantics head alone: validation accuracy " << r->validation_accuracy << " (majority "
            << double(most) / double(all) << ")\n";
  EXPECT_GT(r->validation_accuracy, double(most) / double(all) + 0.1);
  kernels::Model after;
  ASSERT_TRUE(kernels::load_model(dir + "/out/model.segmapnn", &after, &why)) << why;
  EXPECT_NE(after.sem1.w, before.sem1.w);
  EXPECT_EQ(after.conv1.w, before.conv1.w);
  EXPECT_EQ(after.dense2.w, before.dense2.w);
  EXPECT_EQ(after.dec_dense.w, before.dec_dense.w);
  EXPECT_EQ(after.descriptor_mean, before.descriptor_mean);
  EXPECT_EQ(after.descriptor_scale, before.descriptor_scale);
  // The file's head through the kernels calls the training views as the report counts them.
  kernels::Isa isa;
  ASSERT_TRUE(kernels::select_isa(&isa, &why)) << why;
  const kernels::Network net(after);
  kernels::Workspace ws(net, 1);
  size_t right = 0, labelled = 0;
  std::vector<Eigen::Vector3f> scratch;
  for (const auto& o : data.observations) {
    if (o.object == 0 || o.semantic == dataset::kUnknownSemantic) continue;
    kernels::SegmentGrid g;
    dataset::make_grid(o.points, p.augment, nullptr, &scratch, &g);
    std::vector<float> d(static_cast<size_t>(after.descriptor_size));
    float logits[3];
    net.describe(isa, kernels::Precision::kFp32, &g, 1, d.data(), &ws);
    net.classify(d.data(), 1, logits);
    right += static_cast<int>(std::max_element(logits, logits + 3) - logits) == o.semantic;
    ++labelled;
  }
  ASSERT_EQ(labelled, r->train + r->validation);
  const double expected = (r->train_accuracy * double(r->train) + r->validation_accuracy * double(r->validation)) /
                          double(labelled);
  EXPECT_NEAR(double(right) / double(labelled), expected, 0.005);
  auto text = read_file(dir + "/out/semantics.json");
  ASSERT_TRUE(text.ok()) << text.error();
  EXPECT_EQ(nlohmann::json::parse(*text).at("validation_views"), r->validation);
}

TEST(Train, CosineScheduleFallsFromTheRateToItsFloor) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 50; ++trial) {
    TrainParams p;
    p.learning_rate = std::uniform_real_distribution<double>(1e-5, 1e-2)(rng);
    p.epochs = std::uniform_int_distribution<int>(1, 40)(rng);
    p.final_rate_fraction = std::uniform_real_distribution<double>(1e-3, 0.5)(rng);
    const size_t steps = std::uniform_int_distribution<size_t>(1, 200)(rng);
    EXPECT_EQ(learning_rate_at(p, p.epochs - 1, steps - 1, steps), p.learning_rate) << "constant is the default";
    p.schedule = TrainParams::Schedule::cosine;
    EXPECT_DOUBLE_EQ(learning_rate_at(p, 0, 0, steps), p.learning_rate);
    double previous = p.learning_rate;
    for (int e = 0; e < p.epochs; ++e)
      for (size_t s = 0; s < steps; ++s) {
        const double r = learning_rate_at(p, e, s, steps);
        ASSERT_LE(r, previous) << "epoch " << e << " step " << s;
        ASSERT_GE(r, p.learning_rate * p.final_rate_fraction);
        previous = r;
      }
    // Halfway it is the mean of the two ends; the last step is within one step of the floor.
    if (p.epochs % 2 == 0) {
      EXPECT_NEAR(learning_rate_at(p, p.epochs / 2, 0, steps), p.learning_rate * (1 + p.final_rate_fraction) / 2,
                  1e-12);
    }
    const double floor = p.learning_rate * p.final_rate_fraction;
    EXPECT_LT(previous - floor, p.learning_rate * 5.0 / double(p.epochs * steps) + 1e-15);
  }
}

}  // namespace
}  // namespace segmap::train
