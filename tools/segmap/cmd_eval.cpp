// segmap eval: the paper's experiments on evaluation worlds (reference §11.2,
// §12): retrieval ROC/AUC (SegMap vs eigen features vs the autoencoder, int8
// vs fp32), neighbours needed vs completeness, reconstruction, semantics,
// map size and bandwidth, and descriptor ranks of segments tracked across
// real scans.
#include <algorithm>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <sstream>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/description/turns.hpp"
#include "core/io/scan_source.hpp"
#include "tools/eval/eval.hpp"
#include "tools/segmap/cli.hpp"
#include "tools/segmap/plot.hpp"

namespace segmap::cli {
namespace {

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

struct LoadedModel {
  std::string path;
  std::unique_ptr<kernels::Network> net;
  eval::Descriptors desc;  // fp32, of every view; the first model of each kind keeps its in the retrieval's list
};

bool load_models(const std::string& list, std::vector<LoadedModel>* out) {
  for (const auto& path : split_list(list)) {
    kernels::Model m;
    std::string why;
    if (!kernels::load_model(path, &m, &why)) { std::fprintf(stderr, "segmap eval: %s\n", why.c_str()); return false; }
    out->push_back({path, std::make_unique<kernels::Network>(std::move(m)), {}});
  }
  return true;
}

struct Quartiles {
  double p25 = 0, median = 0, p75 = 0, p05 = 0, p95 = 0;
  size_t n = 0;
};
Quartiles quartiles(std::vector<double> v) {
  Quartiles q;
  q.n = v.size();
  if (v.empty()) return q;
  std::sort(v.begin(), v.end());
  auto at = [&](double f) { return v[std::min(v.size() - 1, size_t(f * double(v.size())))]; };
  q.p05 = at(0.05); q.p25 = at(0.25); q.median = at(0.5); q.p75 = at(0.75); q.p95 = at(0.95);
  return q;
}

// Completeness bins of reference §12.5: upper edges 0.1 ... 1.0.
std::vector<Quartiles> rank_bins(const std::vector<eval::RankSample>& samples) {
  std::vector<std::vector<double>> bins(10);
  for (const auto& s : samples) {
    const int b = std::clamp(static_cast<int>(std::ceil(s.completeness * 10.0 - 1e-9)) - 1, 0, 9);
    bins[b].push_back(double(s.rank));
  }
  std::vector<Quartiles> out;
  for (auto& b : bins) out.push_back(quartiles(std::move(b)));
  return out;
}

// The bytes of a robot folder's scans; nullopt when they are gone (a dataset
// outlives the scans it was built from).
std::optional<uint64_t> folder_bytes(const std::string& dir) {
  uint64_t n = 0;
  std::error_code ec;
  std::filesystem::directory_iterator it(dir + "/velodyne", ec);
  if (ec) return std::nullopt;
  for (const auto& e : it)
    if (e.is_regular_file()) n += e.file_size();
  return n;
}

// What every experiment reads: the evaluation views, their correspondences
// between passes, the network inputs, and the models.
struct Evaluation {
  dataset::Dataset data;
  std::vector<std::pair<size_t, size_t>> seqs;
  dataset::SequencePairs corr, corr_same_object;
  eval::Inputs inputs_grid;
  std::vector<LoadedModel> models, aes;
  std::optional<dataset::Dataset> training;
  int turns = 1;
  size_t max_views = 1000;  // --reconstruction-views
};

// A descriptor's retrieval between the passes.
struct Named {
  std::string name;
  eval::Descriptors desc;
  eval::Roc roc, roc_same_object;
};

struct Retrieval {
  std::vector<Named> named;  // segmap first
  std::map<int, std::map<std::string, double>> auc_by_size;
  const Named* find(const std::string& name) const {
    for (const auto& n : named)
      if (n.name == name) return &n;
    return nullptr;
  }
};

struct Reconstruction {
  std::map<int, std::map<std::string, eval::ReconstructionMatch>> by_size;
  std::map<std::string, std::vector<eval::ReconstructionMatch>> by_threshold;  // main models only
  eval::ReconstructionMatch ceiling;
  size_t views = 0;
};

struct Semantics {
  size_t confusion[3][3] = {};
  size_t total = 0, right = 0;
};

struct Size {
  uint64_t raw = 0;
  std::string raw_missing;  // a source whose scans are gone: no raw size
  double duration = 0;
  uint64_t segment_bytes = 0, fp32_bytes = 0, int8_bytes = 0;
};

struct RealTracks {
  bool have = false;
  eval::TrackRanks segmap, eigen, single_segmap, single_eigen;
};

constexpr double kThreshold = 0.75;  // the reference's decoder threshold: the headline
const std::vector<double> kSweep = {0.3, 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9};

// The evaluation data and models from the command line; an exit code on failure.
std::optional<int> load_evaluation(const std::vector<std::string>& inputs, const std::map<std::string, std::string>& opt,
                                   Evaluation* ev) {
  if (inputs.empty()) return usage_error("eval", "expected evaluation datasets or labelled robot folders");
  if (!opt.count("--model")) return usage_error("eval", "needs --model M (the SegMap model)");
  ev->turns = value(opt, "--turns", ev->turns);
  ev->max_views = value(opt, "--reconstruction-views", ev->max_views);
  if (!load_models(opt.at("--model"), &ev->models)) return 1;
  if (opt.count("--ae") && !load_models(opt.at("--ae"), &ev->aes)) return 1;
  if (opt.count("--train")) {
    auto t = dataset::load_dataset(opt.at("--train"));
    if (!t) { std::fprintf(stderr, "segmap eval: %s\n", t.error().c_str()); return 1; }
    ev->training = std::move(*t);
  }
  for (const auto& in : inputs) {
    std::fprintf(stderr, "segmap eval: reading %s\n", in.c_str());
    auto d = dataset::load_or_build(in, dataset::BuildParams{});
    if (!d) { std::fprintf(stderr, "segmap eval: %s\n", d.error().c_str()); return 1; }
    dataset::append(&ev->data, std::move(*d));
  }
  ev->seqs = dataset::sequence_ranges(ev->data);
  ev->corr = dataset::correspondences(ev->data);
  if (ev->corr.empty()) {
    std::fprintf(stderr, "segmap eval: no ground-truth correspondences between passes in the evaluation data\n");
    return 1;
  }
  // Also the pairs of views of one object on two passes wherever they lie
  // (auc_same_object): another facade of a building counted as the same segment.
  ev->corr_same_object = dataset::correspondences(ev->data, dataset::same_object_correspondence());
  std::fprintf(stderr, "segmap eval: %zu views, %zu sequences, %zu correspondences (%zu pairs of one object)\n",
               ev->data.observations.size(), ev->seqs.size(), ev->corr.size(), ev->corr_same_object.size());
  ev->inputs_grid = eval::network_inputs(ev->data);
  return std::nullopt;
}

// 1, 6. Retrieval: ROC and AUC of every descriptor, and per descriptor size (Table I's models).
Retrieval retrieval(Evaluation& ev) {
  const auto& data = ev.data;
  const auto& inputs_grid = ev.inputs_grid;
  const int turns = ev.turns;
  auto& models = ev.models;
  auto& aes = ev.aes;
  Retrieval r;
  auto& named = r.named;
  named.push_back({"segmap", eval::describe(*models[0].net, kernels::Precision::kFp32, inputs_grid, data, turns), {}, {}});
  if (models[0].net->has_int8())
    named.push_back({"segmap_int8", eval::describe(*models[0].net, kernels::Precision::kInt8, inputs_grid, data, turns), {}, {}});
  const size_t eigen_at = named.size();
  named.push_back({"eigen", eval::eigen_descriptors(data), {}, {}});
  eval::Descriptors eigen_standardized = eval::standardized(named.back().desc);
  named.push_back({"eigen_standardized", std::move(eigen_standardized), {}, {}});
  if (ev.training) {
    // The eigen features given the learned scale SegMap's export gives its
    // descriptor: each value's spread within the training set's classes.
    const dataset::Classes classes = dataset::assign_classes(*ev.training, 2, dataset::ClassBy::segment);
    named.push_back({"eigen_within_classes",
                     eval::scaled_within_classes(named[eigen_at].desc, eval::eigen_descriptors(*ev.training), classes.of_observation),
                     {}, {}});
  }
  if (!aes.empty()) named.push_back({"ae", eval::describe(*aes[0].net, kernels::Precision::kFp32, inputs_grid, data, turns), {}, {}});
  for (auto& n : named) {
    n.roc = eval::roc(data, n.desc, ev.corr);
    n.roc_same_object = eval::roc(data, n.desc, ev.corr_same_object);
    std::fprintf(stderr, "segmap eval: AUC %s %.4f (%zu positives, %zu negatives); one object anywhere %.4f\n",
                 n.name.c_str(), n.roc.auc, n.roc.positives, n.roc.negatives, n.roc_same_object.auc);
  }
  // The first of each kind from above; the others described here.
  r.auc_by_size[models[0].net->descriptor_size()]["segmap"] = named[0].roc.auc;
  if (const Named* n = r.find("ae")) r.auc_by_size[aes[0].net->descriptor_size()]["ae"] = n->roc.auc;
  for (auto [kind, list] : {std::pair{"segmap", &models}, std::pair{"ae", &aes}})
    for (size_t k = 1; k < list->size(); ++k) {
      (*list)[k].desc = eval::describe(*(*list)[k].net, kernels::Precision::kFp32, inputs_grid, data, turns);
      const auto roc = eval::roc(data, (*list)[k].desc, ev.corr);
      r.auc_by_size[(*list)[k].net->descriptor_size()][kind] = roc.auc;
      std::fprintf(stderr, "segmap eval: AUC %s %d %.4f\n", kind, (*list)[k].net->descriptor_size(), roc.auc);
    }
  return r;
}

// 2. Neighbours needed vs completeness, per descriptor (int8 left out: it follows fp32).
std::vector<std::pair<std::string, std::vector<Quartiles>>> neighbours(const Evaluation& ev, const Retrieval& r) {
  std::vector<std::pair<std::string, std::vector<Quartiles>>> ranks;
  for (const auto& n : r.named)
    if (n.name != "segmap_int8") ranks.emplace_back(n.name, rank_bins(eval::neighbours_needed(ev.data, n.desc, ev.corr)));
  return ranks;
}

// The main model's descriptors as aligned (with turns > 1 the decoder and the
// semantics head read each view's descriptor as aligned, as the front end
// hands it over: SegmentObservation::aligned_descriptor).
eval::Descriptors aligned(const Evaluation& ev, const kernels::Network& net, const eval::Descriptors& desc) {
  return ev.turns > 1 ? eval::describe(net, kernels::Precision::kFp32, ev.inputs_grid) : desc;
}

// 3. Reconstruction on evenly spread views, per model and descriptor size.
// The same score with the input occupancy as the "decoded" grid is the
// ceiling that the 32x32x16 grid itself allows (clipped points, one-voxel
// radius), so the network's share of a shortfall can be read off. The
// headline reads the reference's threshold; the main models are also
// scored at others, which is what choosing `reconstruct --threshold` needs
// (the weighted loss leans the decoder's probabilities towards occupied).
Reconstruction reconstruction(const Evaluation& ev, const Retrieval& r, const eval::Descriptors& main_aligned) {
  const auto& data = ev.data;
  const auto& inputs_grid = ev.inputs_grid;
  Reconstruction out;
  std::vector<size_t> views;
  const size_t step = std::max<size_t>(1, data.observations.size() / ev.max_views);
  for (size_t i = 0; i < data.observations.size(); i += step) views.push_back(i);
  out.views = views.size();
  // Mean over the views of the match of decoder(i)'s grid with view i, one per threshold.
  auto mean_match = [&](const std::function<void(size_t, float*)>& decoder, const std::vector<double>& thresholds) {
    const Eigen::Vector3f voxels(kernels::kGridX - 1, kernels::kGridY - 1, kernels::kGridZ - 1);
    std::vector<float> prob(kernels::kGridVoxels);
    std::vector<Eigen::Vector3f> decoded;
    std::vector<eval::ReconstructionMatch> sum(thresholds.size());
    for (size_t i : views) {
      decoder(i, prob.data());
      const Alignment& a = inputs_grid.alignments[i];
      const float radius = a.fit.cwiseQuotient(voxels).maxCoeff();  // one voxel
      for (size_t t = 0; t < thresholds.size(); ++t) {
        decoded_points(a, prob.data(), static_cast<float>(thresholds[t]), &decoded);
        const auto m = eval::reconstruction_match(data.observations[i].points, decoded, radius);
        sum[t].original_covered += m.original_covered / double(views.size());
        sum[t].decoded_supported += m.decoded_supported / double(views.size());
      }
    }
    return sum;
  };
  auto reconstruct = [&](const kernels::Network& net, const eval::Descriptors& desc, const std::vector<double>& thresholds) {
    kernels::Isa isa = kernels::Isa::kScalar;
    std::string why;
    if (!kernels::select_isa(&isa, &why)) isa = kernels::Isa::kScalar;
    kernels::Workspace ws(net, 1);
    return mean_match([&](size_t i, float* prob) { net.decode(isa, desc.row(i), 1, prob, &ws); }, thresholds);
  };
  out.ceiling = mean_match([&](size_t i, float* prob) {
    const auto& occ = inputs_grid.grids[i].occupancy;
    std::copy(occ.begin(), occ.end(), prob);
  }, {kThreshold})[0];
  // Each size's score at the headline threshold; the main model of each kind (k == 0) over the sweep too.
  auto score = [&](const char* kind, size_t k, const kernels::Network& net, const eval::Descriptors& desc) {
    const auto matches = reconstruct(net, desc, k == 0 ? kSweep : std::vector<double>{kThreshold});
    const size_t at = k == 0 ? std::find(kSweep.begin(), kSweep.end(), kThreshold) - kSweep.begin() : 0;
    out.by_size[net.descriptor_size()][kind] = matches[at];
    if (k == 0) out.by_threshold[kind] = matches;
  };
  for (size_t k = 0; k < ev.models.size(); ++k)
    score("segmap", k, *ev.models[k].net, k == 0 ? main_aligned : aligned(ev, *ev.models[k].net, ev.models[k].desc));
  for (size_t k = 0; k < ev.aes.size(); ++k)
    score("ae", k, *ev.aes[k].net, aligned(ev, *ev.aes[k].net, k == 0 ? r.find("ae")->desc : ev.aes[k].desc));
  std::fprintf(stderr, "segmap eval: reconstruction ceiling (input occupancy decoded) %.4f\n", out.ceiling.score());
  return out;
}

// 4. Semantics on views with a known object, read as the front end classifies.
Semantics semantics(const Evaluation& ev, const eval::Descriptors& main_aligned) {
  Semantics out;
  for (size_t i = 0; i < ev.data.observations.size(); ++i) {
    if (ev.data.observations[i].object == 0 || ev.data.observations[i].semantic == dataset::kUnknownSemantic) continue;
    float logits[kernels::kSemanticClasses];
    ev.models[0].net->classify(main_aligned.row(i), 1, logits);
    const int got = static_cast<int>(std::max_element(logits, logits + 3) - logits);
    const int want = ev.data.observations[i].semantic;
    ++out.confusion[want][got];
    ++out.total;
    out.right += got == want;
  }
  return out;
}

// 5. Map size and bandwidth: what a robot would send for the evaluation map.
Size map_size(const Evaluation& ev) {
  Size out;
  for (const auto& src : ev.data.sources) {
    const auto bytes = folder_bytes(src);
    if (!bytes) { out.raw_missing = src; break; }
    out.raw += *bytes;
  }
  if (!out.raw_missing.empty())
    std::fprintf(stderr, "segmap eval: %s/velodyne is gone: raw cloud size not measured\n", out.raw_missing.c_str());
  for (const auto& [b, e] : ev.seqs) out.segment_bytes += ev.data.observations[e - 1].points.size() * 3 * sizeof(float);
  for (const auto& o : ev.data.observations) out.duration = std::max(out.duration, o.time);
  const int dim = ev.models[0].net->descriptor_size();
  const uint64_t per_segment_fp32 = dim * 4 + 3 * 4, per_segment_int8 = dim + 4 + 3 * 4;  // + centroid; int8: + scale
  out.fp32_bytes = ev.seqs.size() * per_segment_fp32;
  out.int8_bytes = ev.seqs.size() * per_segment_int8;
  return out;
}

// Real scans: segments tracked across consecutive scans (--real).
Result<RealTracks> real_tracks(const Evaluation& ev, const std::string& folder) {
  RealTracks out;
  auto loaded = io::load_scans({folder});
  if (!loaded) return Error{loaded.error()};
  const std::vector<PointCloud>& scans = *loaded;
  const kernels::Network& net = *ev.models[0].net;
  // Segments of the front end's map on ICP poses (persistent ids), and of single scans followed by centroid.
  const dataset::Dataset tracks = eval::track_segments_with_odometry(scans, FrontEndParams{}, IcpOdometryParams{});
  out.segmap = eval::track_ranks(tracks, eval::describe(net, kernels::Precision::kFp32, eval::network_inputs(tracks), tracks, ev.turns));
  out.eigen = eval::track_ranks(tracks, eval::eigen_descriptors(tracks));
  const dataset::Dataset single = eval::track_segments(scans, FrontEndParams{});
  out.single_segmap = eval::track_ranks(single, eval::describe(net, kernels::Precision::kFp32, eval::network_inputs(single), single, ev.turns));
  out.single_eigen = eval::track_ranks(single, eval::eigen_descriptors(single));
  out.have = true;
  return out;
}

std::string report_json(const Evaluation& ev, const Retrieval& retrieval,
                        const std::vector<std::pair<std::string, std::vector<Quartiles>>>& ranks,
                        const Reconstruction& rec, const Semantics& sem, const Size& size, const RealTracks& real,
                        const std::map<std::string, std::string>& opt) {
  const auto& models = ev.models;
  const auto& data = ev.data;
  const auto& named = retrieval.named;
  auto find = [&](const std::string& name) { return retrieval.find(name); };
  JsonWriter j;
  j.begin_object();
  j.key("model").value(models[0].path);
  j.key("turns").value(static_cast<int64_t>(ev.turns));
  j.key("data").begin_object();
  j.key("views").value(static_cast<uint64_t>(data.observations.size()));
  j.key("sequences").value(static_cast<uint64_t>(ev.seqs.size()));
  j.key("correspondences").value(static_cast<uint64_t>(ev.corr.size()));
  j.key("correspondences_same_object").value(static_cast<uint64_t>(ev.corr_same_object.size()));
  j.key("sources").array(data.sources.begin(), data.sources.end());
  j.end_object();
  j.key("auc").begin_object();
  for (const char* k : {"segmap", "eigen", "eigen_standardized", "eigen_within_classes", "ae", "segmap_int8"}) {
    j.key(k);
    if (const Named* n = find(k)) j.value(n->roc.auc);
    else j.value(std::string(k) == "eigen_within_classes" ? "not evaluated (no --train given)" : "not evaluated (no model given)");
  }
  j.end_object();
  j.key("roc_pairs").begin_object();
  j.key("positives").value(static_cast<uint64_t>(named[0].roc.positives));
  j.key("negatives").value(static_cast<uint64_t>(named[0].roc.negatives));
  j.end_object();
  const double eigen_auc = find("eigen")->roc.auc;
  j.key("auc_gain_over_eigen").value((named[0].roc.auc - eigen_auc) / eigen_auc);
  const double eigen_standardized_auc = find("eigen_standardized")->roc.auc;
  j.key("auc_gain_over_eigen_standardized").value((named[0].roc.auc - eigen_standardized_auc) / eigen_standardized_auc);
  if (const Named* n = find("eigen_within_classes"))
    j.key("auc_gain_over_eigen_within_classes").value((named[0].roc.auc - n->roc.auc) / n->roc.auc);
  // {"segmap": [{"completeness_upper": 0.25, "positives": n, "auc": a}, ...], ...}
  j.key("auc_by_completeness").begin_object();
  for (const auto& n : named) {
    j.key(n.name).begin_array();
    for (size_t q = 0; q < n.roc.quarter_auc.size(); ++q) {
      j.begin_object();
      j.key("completeness_upper").value(0.25 * double(q + 1));
      j.key("positives").value(static_cast<uint64_t>(n.roc.quarter_positives[q]));
      j.key("auc").value(n.roc.quarter_auc[q]);
      j.end_object();
    }
    j.end_array();
  }
  j.end_object();
  j.key("auc_same_object").begin_object();  // positives: one object on two passes, wherever its views lie
  for (const auto& n : named) j.key(n.name).value(n.roc_same_object.auc);
  j.key("positives").value(static_cast<uint64_t>(named[0].roc_same_object.positives));
  j.key("gain_over_eigen").value((named[0].roc_same_object.auc - find("eigen")->roc_same_object.auc) /
                                 find("eigen")->roc_same_object.auc);
  j.end_object();
  if (const Named* q = find("segmap_int8")) j.key("int8_auc_difference").value(q->roc.auc - named[0].roc.auc);
  // {"16": {"ae": x, "segmap": y}, ...}
  auto by_size = [&](const char* key, const std::map<int, std::map<std::string, double>>& table) {
    j.key(key).begin_object();
    for (const auto& [size, by] : table) {
      j.key(std::to_string(size)).begin_object();
      for (const auto& [k, v] : by) j.key(k).value(v);
      j.end_object();
    }
    j.end_object();
  };
  by_size("auc_by_size", retrieval.auc_by_size);
  std::map<int, std::map<std::string, double>> reconstruction_score;
  for (const auto& [size, by] : rec.by_size)
    for (const auto& [k, m] : by) reconstruction_score[size][k] = m.score();
  by_size("reconstruction", reconstruction_score);
  auto parts = [&](const eval::ReconstructionMatch& m) {
    j.key("original_covered").value(m.original_covered);
    j.key("decoded_supported").value(m.decoded_supported);
  };
  j.key("reconstruction_parts").begin_object();  // {"64": {"segmap": {"original_covered": a, "decoded_supported": b}}}
  for (const auto& [size, by] : rec.by_size) {
    j.key(std::to_string(size)).begin_object();
    for (const auto& [k, m] : by) {
      j.key(k).begin_object();
      parts(m);
      j.end_object();
    }
    j.end_object();
  }
  j.end_object();
  j.key("reconstruction_ceiling").begin_object();  // the input occupancy decoded: what the grid allows
  j.key("score").value(rec.ceiling.score());
  parts(rec.ceiling);
  j.end_object();
  // {"segmap": [{"threshold": 0.3, "score": s, "original_covered": a, "decoded_supported": b}, ...], "ae": [...]}
  j.key("reconstruction_by_threshold").begin_object();
  for (const auto& [k, list] : rec.by_threshold) {
    j.key(k).begin_array();
    for (size_t t = 0; t < kSweep.size(); ++t) {
      j.begin_object();
      j.key("threshold").value(kSweep[t]);
      j.key("score").value(list[t].score());
      parts(list[t]);
      j.end_object();
    }
    j.end_array();
  }
  j.end_object();
  j.key("reconstruction_threshold").value(kThreshold);
  j.key("reconstruction_views").value(static_cast<uint64_t>(rec.views));
  j.key("semantics_accuracy").value(sem.total ? double(sem.right) / double(sem.total) : 0.0);
  j.key("semantics_confusion").begin_array();  // rows: truth other, vehicle, building
  for (const auto& row : sem.confusion) j.array(std::begin(row), std::end(row));
  j.end_array();
  j.key("neighbours_needed").begin_object();
  for (const auto& [name, bins] : ranks) {
    j.key(name).begin_array();
    for (size_t b = 0; b < bins.size(); ++b) {
      j.begin_object();
      j.key("completeness_upper").value(0.1 * double(b + 1));
      j.key("views").value(static_cast<uint64_t>(bins[b].n));
      j.key("p25").value(bins[b].p25).key("median").value(bins[b].median).key("p75").value(bins[b].p75);
      j.end_object();
    }
    j.end_array();
  }
  j.end_object();
  j.key("size").begin_object();
  j.key("duration_s").value(size.duration);
  j.key("segments").value(static_cast<uint64_t>(ev.seqs.size()));
  j.key("raw_clouds_bytes");
  if (size.raw_missing.empty()) j.value(size.raw);
  else j.value("not measured: " + size.raw_missing + "/velodyne is gone");
  j.key("segment_points_bytes").value(size.segment_bytes);
  j.key("descriptors_fp32_bytes").value(size.fp32_bytes);
  j.key("descriptors_int8_bytes").value(size.int8_bytes);
  if (size.duration > 0) {
    j.key("bandwidth_bytes_per_s").begin_object();
    if (size.raw_missing.empty()) j.key("raw_clouds").value(double(size.raw) / size.duration);
    j.key("segment_points").value(double(size.segment_bytes) / size.duration);
    j.key("descriptors_fp32").value(double(size.fp32_bytes) / size.duration);
    j.key("descriptors_int8").value(double(size.int8_bytes) / size.duration);
    j.end_object();
  }
  j.end_object();
  if (real.have) {
    auto track_ranks = [&](const char* key, const char* how, const eval::TrackRanks& a, const eval::TrackRanks& b) {
      j.key(key).begin_object();
      j.key("source").value(opt.at("--real"));
      j.key("tracking").value(how);
      for (auto [name, t] : {std::pair{"segmap", a}, std::pair{"eigen", b}}) {
        j.key(name).begin_object();
        j.key("tracks").value(static_cast<uint64_t>(t.tracks)).key("views").value(static_cast<uint64_t>(t.views));
        j.key("median_rank").value(t.median_rank).key("top1").value(t.top1).key("top5").value(t.top5);
        j.key("mean_reciprocal_rank").value(t.mean_reciprocal_rank);
        j.end_object();
      }
      j.end_object();
    };
    track_ranks("real_tracked_segments", "front end on ICP odometry poses: one track per persistent segment id",
                real.segmap, real.eigen);
    track_ranks("real_single_scan_segments", "each scan segmented alone, segments followed by centroid",
                real.single_segmap, real.single_eigen);
  }
  j.end_object();
  return j.str() + "\n";
}

// The ROC and neighbours-needed plots (gnuplot PNG) into --plots; an exit code.
int plots(const std::string& dir, const std::vector<Named>& named,
          const std::vector<std::pair<std::string, std::vector<Quartiles>>>& ranks) {
  std::filesystem::create_directories(dir);
  std::string roc_plot = "set terminal png size 900,800 noenhanced\nset output '" + dir +
                         "/roc.png'\nset xlabel 'false positive rate'\nset ylabel 'true positive rate'\n"
                         "set logscale x\nset xrange [1e-4:1]\nset yrange [0:1]\nset key bottom right\n"
                         "set title 'Retrieval ROC (L2 distance threshold)'\nplot ";
  for (size_t k = 0; k < named.size(); ++k) {
    std::string dat;
    for (size_t i = 0; i < named[k].roc.fpr.size(); ++i)
      dat += std::to_string(std::max(named[k].roc.fpr[i], 1e-5)) + " " + std::to_string(named[k].roc.tpr[i]) + "\n";
    const std::string file = dir + "/roc_" + named[k].name + ".dat";
    if (auto s = write_file_atomically(file, dat, false); !s) { std::fprintf(stderr, "segmap eval: %s\n", s.error().c_str()); return 1; }
    char title[128];
    std::snprintf(title, sizeof title, "%s (AUC %.3f)", named[k].name.c_str(), named[k].roc.auc);
    roc_plot += std::string(k ? ", " : "") + "'" + file + "' using 1:2 with lines lw 2 title '" + title + "'";
  }
  if (int rc = run_gnuplot("eval", dir + "/roc.gp", roc_plot + "\n"); rc != 0) return rc;
  // Box plot per completeness bin (quartiles as boxes, 5-95 % would need all samples: whiskers = quartiles).
  std::string rank_plot = "set terminal png size 1100,700 noenhanced\nset output '" + dir +
                          "/neighbours_vs_completeness.png'\nset logscale y\nset yrange [1:6000]\n"
                          "set xlabel 'segment completeness'\nset ylabel 'neighbours needed (log)'\n"
                          "set boxwidth 0.025\nset style fill solid 0.5\nset key top right\n"
                          "set title 'Neighbours needed to retrieve the corresponding segment'\nplot ";
  for (size_t k = 0; k < ranks.size(); ++k) {
    std::string dat;
    for (size_t b = 0; b < ranks[k].second.size(); ++b) {
      const auto& q = ranks[k].second[b];
      if (q.n == 0) continue;
      const double x = 0.1 * double(b) + 0.05 + 0.027 * (double(k) - 1.0);
      dat += std::to_string(x) + " " + std::to_string(std::max(1.0, q.p25)) + " " + std::to_string(std::max(1.0, q.p25)) +
             " " + std::to_string(std::max(1.0, q.p75)) + " " + std::to_string(std::max(1.0, q.p75)) + " " +
             std::to_string(std::max(1.0, q.median)) + "\n";
    }
    const std::string file = dir + "/neighbours_" + ranks[k].first + ".dat";
    if (auto s = write_file_atomically(file, dat, false); !s) { std::fprintf(stderr, "segmap eval: %s\n", s.error().c_str()); return 1; }
    rank_plot += std::string(k ? ", " : "") + "'" + file + "' using 1:3:2:5:4 with candlesticks title '" +
                 ranks[k].first + " (quartiles)', '" + file + "' using 1:6:6:6:6 with candlesticks lc rgb 'black' notitle";
  }
  if (int rc = run_gnuplot("eval", dir + "/neighbours.gp", rank_plot + "\n"); rc != 0) return rc;
  std::fprintf(stderr, "segmap eval: wrote %s/roc.png and %s/neighbours_vs_completeness.png\n", dir.c_str(), dir.c_str());
  return 0;
}

// The experiments in the paper's order, then the report and the plots.
int run_eval(const std::vector<std::string>& inputs, const std::map<std::string, std::string>& opt) {
  Evaluation ev;
  if (auto rc = load_evaluation(inputs, opt, &ev)) return *rc;
  const Retrieval found = retrieval(ev);
  const auto ranks = neighbours(ev, found);
  const eval::Descriptors main_aligned = aligned(ev, *ev.models[0].net, found.named[0].desc);
  const Reconstruction rec = reconstruction(ev, found, main_aligned);
  const Semantics sem = semantics(ev, main_aligned);
  const Size size = map_size(ev);
  RealTracks real;
  if (opt.count("--real")) {
    auto r = real_tracks(ev, opt.at("--real"));
    if (!r) { std::fprintf(stderr, "segmap eval: %s\n", r.error().c_str()); return 1; }
    real = std::move(*r);
  }
  if (!emit_report("eval", opt, report_json(ev, found, ranks, rec, sem, size, real, opt))) return 1;
  if (!opt.count("--plots")) return 0;
  return plots(opt.at("--plots"), found.named, ranks);
}

}  // namespace

const Command& eval_command() {
  static const Command cmd{
      "eval",
      "eval --model M[,M16,...] [--ae A[,A16,...]] EVAL... [--json out.json] [--plots DIR] [--real SCANS] [--train DATASET] [--turns K]",
      "The paper's evaluation on datasets or labelled robot folders of evaluation worlds: retrieval ROC/AUC\n"
      "(SegMap, int8, eigen features, autoencoder), neighbours needed vs completeness, reconstruction per\n"
      "descriptor size, semantics accuracy, map size and bandwidth; with --real, descriptor ranks of segments\n"
      "tracked across consecutive real scans.",
      {{"--model", true, "SegMap model file(s), the first is evaluated in full; more sizes for the reconstruction table"},
       {"--ae", true, "autoencoder baseline model file(s)"},
       {"--json", true, "write the report here"},
       {"--plots", true, "draw roc.png and neighbours_vs_completeness.png (gnuplot) into this folder"},
       {"--real", true, "real scans (a .pcd/.ply/.bin folder) for the tracked-segment ranks"},
       {"--train", true, "the training dataset: also the eigen features scaled by their spread within its segment classes"},
       {"--turns", true, "describe each view as the mean over K turns about z, as description.turns does (default 1); reconstruction and semantics read the view as aligned",
        Kind::kInteger, 1, kMaxTurns},
       {"--reconstruction-views", true, "views decoded for the reconstruction score (default 1000)", Kind::kInteger, 1}},
      run_eval};
  return cmd;
}

}  // namespace segmap::cli
