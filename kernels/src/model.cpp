#include "segmap/kernels/model.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <random>

#include "segmap/format/envelope.hpp"
#include "segmap/kernels/network_input.hpp"

namespace segmap::kernels {
namespace {

constexpr format::Envelope kModelFile{"SEGMAPNN", 4, 1, 1, "model"};
constexpr uint8_t kF32 = 1;
constexpr uint8_t kI8 = 2;

struct Entry {
  std::string name;
  std::vector<uint32_t> dims;
  const std::vector<float>* data;  // writing
};

std::vector<std::pair<std::string, std::vector<int8_t>*>> int8_tensors_of(Model& m) {
  if (!m.has_int8) return {};
  return {{"q.conv2.w", &m.q_conv2.w}, {"q.conv3.w", &m.q_conv3.w}, {"q.dense1.w", &m.q_dense1.w}};
}

// The fp32 side of the int8 layers (scales), as 1-element vectors for in_scale.
struct ScaleRefs {
  std::vector<std::pair<std::string, std::vector<float>*>> vectors;
  std::vector<std::pair<std::string, float*>> scalars;
};
ScaleRefs int8_scales_of(Model& m) {
  ScaleRefs r;
  if (!m.has_int8) return r;
  for (auto [n, l] : {std::pair<const char*, Int8Layer*>{"q.conv2", &m.q_conv2}, {"q.conv3", &m.q_conv3},
                      {"q.dense1", &m.q_dense1}}) {
    r.vectors.emplace_back(std::string(n) + ".w_scale", &l->w_scale);
    r.scalars.emplace_back(std::string(n) + ".in_scale", &l->in_scale);
  }
  return r;
}

std::vector<std::pair<std::string, std::vector<float>*>> standardization_of(Model& m) {
  if (m.descriptor_mean.empty() && m.descriptor_scale.empty()) return {};
  return {{"enc.descriptor.mean", &m.descriptor_mean}, {"enc.descriptor.scale", &m.descriptor_scale}};
}

std::vector<std::pair<std::string, std::vector<float>*>> tensors_of(Model& m) {
  std::vector<std::pair<std::string, std::vector<float>*>> t;
  auto conv = [&](const char* n, ConvLayer& l, bool bias) {
    t.emplace_back(std::string(n) + ".w", &l.w);
    if (bias) t.emplace_back(std::string(n) + ".b", &l.b);
  };
  auto dense = [&](const char* n, DenseLayer& l) {
    t.emplace_back(std::string(n) + ".w", &l.w);
    t.emplace_back(std::string(n) + ".b", &l.b);
  };
  conv("enc.conv1", m.conv1, true);
  conv("enc.conv2", m.conv2, true);
  conv("enc.conv3", m.conv3, true);
  dense("enc.dense1", m.dense1);
  dense("enc.dense2", m.dense2);
  dense("sem.dense1", m.sem1);
  dense("sem.dense2", m.sem2);
  dense("dec.dense1", m.dec_dense);
  conv("dec.deconv1", m.deconv1, false);
  conv("dec.deconv2", m.deconv2, false);
  conv("dec.deconv3", m.deconv3, false);
  return t;
}

// Expected shape of every tensor for descriptor size D.
std::vector<uint32_t> expected_dims(const std::string& name, uint32_t D) {
  constexpr uint32_t flat = 8 * 8 * 4 * 64 + 3;  // conv3's output ++ the 3 scales
  if (name == "enc.conv1.w") return {3, 3, 3, 1, 32};
  if (name == "enc.conv1.b") return {32};
  if (name == "enc.conv2.w") return {3, 3, 3, 32, 64};
  if (name == "enc.conv2.b") return {64};
  if (name == "enc.conv3.w") return {3, 3, 3, 64, 64};
  if (name == "enc.conv3.b") return {64};
  if (name == "enc.dense1.w") return {flat, 512};
  if (name == "enc.dense1.b") return {512};
  if (name == "enc.dense2.w") return {512, D};
  if (name == "enc.dense2.b") return {D};
  if (name == "enc.descriptor.mean" || name == "enc.descriptor.scale") return {D};
  if (name == "sem.dense1.w") return {D, 64};
  if (name == "sem.dense1.b") return {64};
  if (name == "sem.dense2.w") return {64, kSemanticClasses};
  if (name == "sem.dense2.b") return {kSemanticClasses};
  if (name == "dec.dense1.w") return {D, 8192};
  if (name == "dec.dense1.b") return {8192};
  if (name == "dec.deconv1.w" || name == "dec.deconv2.w") return {3, 3, 3, 32, 32};
  if (name == "dec.deconv3.w") return {3, 3, 3, 32, 1};
  if (name == "q.conv2.w") return {27, 32, 64};
  if (name == "q.conv3.w") return {27, 64, 64};
  if (name == "q.dense1.w") return {16384, 512};
  if (name == "q.conv2.w_scale" || name == "q.conv3.w_scale") return {64};
  if (name == "q.dense1.w_scale") return {512};
  if (name == "q.conv2.in_scale" || name == "q.conv3.in_scale" || name == "q.dense1.in_scale") return {1};
  return {};
}

size_t product(const std::vector<uint32_t>& d) {
  size_t n = 1;
  for (uint32_t v : d) n *= v;
  return n;
}

void set_shapes(Model& m) {
  const int D = m.descriptor_size;
  auto conv = [](ConvLayer& l, int ci, int co) { l.cin = ci; l.cout = co; };
  auto dense = [](DenseLayer& l, int i, int o) { l.in = i; l.out = o; };
  conv(m.conv1, 1, 32); conv(m.conv2, 32, 64); conv(m.conv3, 64, 64);
  dense(m.dense1, 16387, 512); dense(m.dense2, 512, D);
  dense(m.sem1, D, 64); dense(m.sem2, 64, kSemanticClasses);
  dense(m.dec_dense, D, 8192);
  conv(m.deconv1, 32, 32); conv(m.deconv2, 32, 32); conv(m.deconv3, 32, 1);
}

template <typename T>
void put(std::string& out, T v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); }

}  // namespace

Model random_model(uint64_t seed, int descriptor_size) {
  Model m;
  m.descriptor_size = descriptor_size;
  set_shapes(m);
  std::mt19937_64 rng(seed);
  auto fill = [&](std::vector<float>& w, size_t n, double fan_in, double fan_out) {
    const double limit = std::sqrt(6.0 / (fan_in + fan_out));
    std::uniform_real_distribution<float> u(static_cast<float>(-limit), static_cast<float>(limit));
    w.resize(n);
    for (auto& v : w) v = u(rng);
  };
  auto bias = [&](std::vector<float>& b, size_t n) {
    std::uniform_real_distribution<float> u(-0.05f, 0.15f);
    b.resize(n);
    for (auto& v : b) v = u(rng);
  };
  auto conv = [&](ConvLayer& l, bool has_bias) {
    fill(l.w, 27u * l.cin * l.cout, 27.0 * l.cin, 27.0 * l.cout);
    if (has_bias) bias(l.b, l.cout);
  };
  auto dense = [&](DenseLayer& l) {
    fill(l.w, static_cast<size_t>(l.in) * l.out, l.in, l.out);
    bias(l.b, l.out);
  };
  conv(m.conv1, true); conv(m.conv2, true); conv(m.conv3, true);
  dense(m.dense1); dense(m.dense2); dense(m.sem1); dense(m.sem2); dense(m.dec_dense);
  conv(m.deconv1, false); conv(m.deconv2, false); conv(m.deconv3, false);
  return m;
}

bool validate(const Model& m, std::string* error) {
  if (m.descriptor_size < 1 || m.descriptor_size > 4096) {
    *error = "descriptor size " + std::to_string(m.descriptor_size) + " is outside [1, 4096]";
    return false;
  }
  Model& mm = const_cast<Model&>(m);
  for (const auto& [name, data] : tensors_of(mm)) {
    const size_t want = product(expected_dims(name, static_cast<uint32_t>(m.descriptor_size)));
    if (data->size() != want) {
      *error = name + ": " + std::to_string(data->size()) + " values where the architecture needs " +
               std::to_string(want);
      return false;
    }
    for (float v : *data)
      if (!std::isfinite(v)) { *error = name + ": non-finite weight"; return false; }
  }
  for (const auto& [name, data] : int8_tensors_of(mm))
    if (data->size() != product(expected_dims(name, 0))) {
      *error = name + ": " + std::to_string(data->size()) + " values where the architecture needs " +
               std::to_string(product(expected_dims(name, 0)));
      return false;
    }
  const ScaleRefs scales = int8_scales_of(mm);
  for (const auto& [name, data] : scales.vectors)
    if (data->size() != product(expected_dims(name, 0))) { *error = name + ": wrong size"; return false; }
  for (const auto& [name, v] : scales.scalars)
    if (!(*v > 0) || !std::isfinite(*v)) { *error = name + ": must be a positive finite scale"; return false; }
  for (const auto& [name, data] : standardization_of(mm)) {
    if (data->size() != static_cast<size_t>(m.descriptor_size)) {
      *error = name + ": " + std::to_string(data->size()) + " values where the descriptor has " +
               std::to_string(m.descriptor_size);
      return false;
    }
    const bool scale = name == "enc.descriptor.scale";
    for (float v : *data)
      if (!std::isfinite(v) || (scale && !(v > 0))) {
        *error = name + (scale ? ": every scale must be positive and finite" : ": non-finite value");
        return false;
      }
  }
  return true;
}

void standardize(const Model& m, float* descriptors, int n) {
  if (m.descriptor_mean.empty()) return;
  const int D = m.descriptor_size;
  for (int i = 0; i < n; ++i) {
    float* d = descriptors + static_cast<size_t>(i) * D;
    for (int k = 0; k < D; ++k) d[k] = (d[k] - m.descriptor_mean[k]) / m.descriptor_scale[k];
  }
}

bool save_model(const Model& model, const std::string& path, std::string* error) {
  if (!validate(model, error)) return false;
  Model& m = const_cast<Model&>(model);
  struct Out {
    std::string name;
    uint8_t dtype;
    const char* data;
    size_t bytes;
  };
  std::vector<Out> outs;
  for (const auto& [name, data] : tensors_of(m))
    outs.push_back({name, kF32, reinterpret_cast<const char*>(data->data()), data->size() * 4});
  for (const auto& [name, data] : int8_tensors_of(m))
    outs.push_back({name, kI8, reinterpret_cast<const char*>(data->data()), data->size()});
  const ScaleRefs scales = int8_scales_of(m);
  for (const auto& [name, data] : scales.vectors)
    outs.push_back({name, kF32, reinterpret_cast<const char*>(data->data()), data->size() * 4});
  for (const auto& [name, v] : scales.scalars) outs.push_back({name, kF32, reinterpret_cast<const char*>(v), 4});
  for (const auto& [name, data] : standardization_of(m))
    outs.push_back({name, kF32, reinterpret_cast<const char*>(data->data()), data->size() * 4});
  std::string head;
  format::begin(&head, kModelFile);
  put(head, static_cast<uint32_t>(outs.size()));
  // First pass sizes the table, so that payload offsets are known.
  size_t table = 0;
  for (const auto& o : outs) table += 2 + o.name.size() + 2 + 4 * expected_dims(o.name, m.descriptor_size).size() + 16;
  size_t offset = (head.size() + table + 63) / 64 * 64;
  std::string payload;
  for (const auto& o : outs) {
    const auto dims = expected_dims(o.name, m.descriptor_size);
    put(head, static_cast<uint16_t>(o.name.size()));
    head += o.name;
    put(head, o.dtype);
    put(head, static_cast<uint8_t>(dims.size()));
    for (uint32_t d : dims) put(head, d);
    put(head, static_cast<uint64_t>(offset + payload.size()));
    put(head, static_cast<uint64_t>(o.bytes));
    payload.append(o.data, o.bytes);
    payload.resize((payload.size() + 63) / 64 * 64, '\0');
  }
  head.resize(offset, '\0');
  std::string bytes = head + payload;
  format::seal(&bytes);

  // Atomic replace: temp file, fsync, rename, fsync of the directory.
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) { *error = tmp + ": cannot create: " + std::strerror(errno); return false; }
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) { *error = tmp + ": write failed: " + std::strerror(errno); ::close(fd); ::unlink(tmp.c_str()); return false; }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0 || ::rename(tmp.c_str(), path.c_str()) != 0) {
    *error = path + ": cannot complete the write: " + std::strerror(errno);
    ::unlink(tmp.c_str());
    return false;
  }
  const size_t slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash + 1);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) { ::fsync(dfd); ::close(dfd); }
  return true;
}

bool load_model(const std::string& path, Model* m, std::string* error, uint32_t* file_crc) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) { *error = path + ": cannot open: " + std::strerror(errno); return false; }
  struct stat st {};
  ::fstat(fd, &st);
  std::string bytes(static_cast<size_t>(st.st_size), '\0');
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::read(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    done += static_cast<size_t>(n);
  }
  ::close(fd);
  if (done != bytes.size()) { *error = path + ": read failed at offset " + std::to_string(done); return false; }
  return parse_model(bytes, path, m, error, file_crc);
}

bool parse_model(const std::string& bytes, const std::string& name, Model* out, std::string* error, uint32_t* file_crc) {
  auto fail = [&](const std::string& why) { *error = name + ": " + why; return false; };
  uint32_t version = 0, count = 0;
  if (!format::open(bytes, kModelFile, name, &version, error)) return false;
  if (bytes.size() < kModelFile.min_bytes() + 4) return fail("file of " + std::to_string(bytes.size()) + " bytes is too short for a model");
  std::memcpy(&count, bytes.data() + kModelFile.header_bytes(), 4);
  const size_t end = bytes.size() - 4;
  size_t pos = kModelFile.header_bytes() + 4;  // after the tensor count
  auto need = [&](size_t n) { return pos + n <= end; };
  Model m;
  struct Found {
    std::vector<uint32_t> dims;
    uint8_t dtype;
    uint64_t offset, bytes;
  };
  std::map<std::string, Found> table;
  for (uint32_t i = 0; i < count; ++i) {
    const size_t entry_at = pos;
    uint16_t len;
    if (!need(2)) return fail("tensor table ends early at offset " + std::to_string(pos));
    std::memcpy(&len, bytes.data() + pos, 2);
    pos += 2;
    if (!need(len + 2u)) return fail("tensor table ends early at offset " + std::to_string(pos));
    const std::string tname = bytes.substr(pos, len);
    pos += len;
    const uint8_t dtype = static_cast<uint8_t>(bytes[pos]), rank = static_cast<uint8_t>(bytes[pos + 1]);
    pos += 2;
    if (dtype != kF32 && dtype != kI8)
      return fail(tname + ": unsupported dtype " + std::to_string(dtype) + " at offset " + std::to_string(entry_at));
    if (rank > 8 || !need(4u * rank + 16)) return fail(tname + ": bad table entry at offset " + std::to_string(entry_at));
    std::vector<uint32_t> dims(rank);
    if (rank > 0) std::memcpy(dims.data(), bytes.data() + pos, 4u * rank);  // rank 0: data() may be null (fuzz_model)
    pos += 4u * rank;
    uint64_t off, nbytes;
    std::memcpy(&off, bytes.data() + pos, 8);
    std::memcpy(&nbytes, bytes.data() + pos + 8, 8);
    pos += 16;
    if (off > end || nbytes > end - off) return fail(tname + ": data at offset " + std::to_string(off) + " runs past the end");
    if (nbytes != product(dims) * (dtype == kF32 ? 4 : 1))
      return fail(tname + ": " + std::to_string(nbytes) + " bytes do not match its shape");
    if (table.count(tname)) return fail(tname + ": appears twice");
    table[tname] = {dims, dtype, off, nbytes};
  }
  auto d2 = table.find("enc.dense2.b");
  if (d2 == table.end() || d2->second.dims.size() != 1) return fail("missing enc.dense2.b (descriptor size)");
  m.descriptor_size = static_cast<int>(d2->second.dims[0]);
  m.has_int8 = table.count("q.conv2.w") > 0;
  set_shapes(m);
  // Either tensor present asks for both (take() names the one missing).
  if (table.count("enc.descriptor.mean") || table.count("enc.descriptor.scale")) {
    m.descriptor_mean.resize(1);
    m.descriptor_scale.resize(1);
  }
  // Takes one tensor out of the table into `dst` after checking shape and type.
  auto take = [&](const std::string& tname, uint8_t dtype, auto&& dst) -> bool {
    auto it = table.find(tname);
    if (it == table.end()) return fail("missing tensor " + tname);
    const auto want = expected_dims(tname, static_cast<uint32_t>(m.descriptor_size));
    if (it->second.dims != want || it->second.dtype != dtype) {
      std::string got, exp;
      for (auto d : it->second.dims) got += (got.empty() ? "" : "x") + std::to_string(d);
      for (auto d : want) exp += (exp.empty() ? "" : "x") + std::to_string(d);
      return fail(tname + ": shape " + got + " (dtype " + std::to_string(it->second.dtype) +
                  ") where the architecture needs " + exp + " (dtype " + std::to_string(dtype) + ")");
    }
    dst(product(want), bytes.data() + it->second.offset, it->second.bytes);
    table.erase(it);
    return true;
  };
  // A tensor's bytes into a vector of its element type.
  auto copy_to = [](auto* d) {
    return [d](size_t n, const char* src, size_t nb) {
      d->resize(n);
      std::memcpy(d->data(), src, nb);
    };
  };
  for (auto& [tname, data] : tensors_of(m))
    if (!take(tname, kF32, copy_to(data))) return false;
  for (auto& [tname, data] : int8_tensors_of(m))
    if (!take(tname, kI8, copy_to(data))) return false;
  const ScaleRefs scales = int8_scales_of(m);
  for (auto& [tname, data] : scales.vectors)
    if (!take(tname, kF32, copy_to(data))) return false;
  for (auto& [tname, v] : scales.scalars)
    if (!take(tname, kF32, [&, p = v](size_t, const char* src, size_t) { std::memcpy(p, src, 4); }))
      return false;
  for (auto& [tname, data] : standardization_of(m))
    if (!take(tname, kF32, copy_to(data))) return false;
  if (!table.empty()) return fail("unknown tensor " + table.begin()->first);
  if (!validate(m, error)) return fail(*error);
  if (m.has_int8) prepare_int8(&m);
  *out = std::move(m);
  if (file_crc) std::memcpy(file_crc, bytes.data() + bytes.size() - 4, 4);
  return true;
}

void prepare_int8(Model* m) {
  auto prep = [](Int8Layer& l, int taps, int cin, int cout) {
    l.taps = taps; l.cin = cin; l.cout = cout;
    l.packed.resize(l.w.size());
    for (int t = 0; t < taps; ++t)
      for (int ci = 0; ci < cin; ++ci)
        for (int co = 0; co < cout; ++co)
          l.packed[((static_cast<size_t>(t) * (cin / 4) + ci / 4) * cout + co) * 4 + ci % 4] =
              l.w[(static_cast<size_t>(t) * cin + ci) * cout + co];
    l.multiplier.resize(cout);
    for (int co = 0; co < cout; ++co) l.multiplier[co] = l.in_scale * l.w_scale[co];
  };
  prep(m->q_conv2, 27, 32, 64);
  prep(m->q_conv3, 27, 64, 64);
  prep(m->q_dense1, 1, 16384, 512);
  // dense1 is read one tile of 64 outputs at a time: store each tile's rows
  // contiguously, [512 / 64][16384 / 4][64][4], so that a tile streams in order.
  auto& d = m->q_dense1;
  AlignedVector<int8_t> tiled(d.packed.size());
  for (int t = 0; t < 512 / 64; ++t)
    for (int g = 0; g < 16384 / 4; ++g)
      std::memcpy(tiled.data() + (static_cast<size_t>(t) * 4096 + g) * 256,
                  d.packed.data() + (static_cast<size_t>(g) * 512 + t * 64) * 4, 256);
  d.packed = std::move(tiled);
}

}  // namespace segmap::kernels
