// Readers and writers on real files and on every kind of malformed input.
#include <bit>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "core/common/files.hpp"
#include "core/io/kitti.hpp"
#include "core/io/pcd.hpp"
#include "core/io/ply.hpp"
#include "core/io/ply_scan.hpp"
#include "core/io/scan_source.hpp"
#include "core/io/trajectory.hpp"
#include "test_support.hpp"

namespace segmap::io {
namespace {

using ::testing::HasSubstr;

std::string write(const std::string& dir, const std::string& name, const std::string& bytes) {
  const std::string path = dir + "/" + name;
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

std::string floats(std::initializer_list<float> v) {
  std::string s(v.size() * 4, '\0');
  std::memcpy(s.data(), v.begin(), s.size());
  return s;
}

const std::string kMulls = "data/mulls_demo_16scans/demo_data/pcd/000000.pcd";
const std::string kKittiBin = "data/kitti_object_6frames/training/velodyne/000000.bin";

TEST(Pcd, ReadsTheRealBinaryScan) {
  SEGMAP_REQUIRE_SHARED(kMulls);
  auto c = read_pcd(test::shared_path(kMulls));
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c->size(), 124668u);  // POINTS in its header
  EXPECT_NEAR(c->x[0], 52.90f, 0.01f);  // first point per SOURCE.md: (52.90, 0.02, 2.00)
  EXPECT_NEAR(c->y[0], 0.02f, 0.01f);
  EXPECT_NEAR(c->z[0], 2.00f, 0.01f);
}

TEST(Pcd, AsciiAndBinaryWithAnyFieldOrderAgree) {
  const std::string ascii =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity z y x\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
      "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n7 3 2 1\n8 6 5 4\n";
  auto a = parse_pcd(ascii, "a.pcd");
  ASSERT_TRUE(a.ok()) << a.error();
  ASSERT_EQ(a->size(), 2u);
  EXPECT_EQ(a->point(1), Eigen::Vector3f(4, 5, 6));
  EXPECT_EQ(a->intensity[1], 8.f);
  // Binary with a double x, a uint8 field in between and a 3-count field.
  std::string bin = "VERSION 0.7\nFIELDS x rgb normal y z\nSIZE 8 1 4 4 4\nTYPE F U F F F\nCOUNT 1 1 3 1 1\n"
                    "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n";
  const double x = 1.5;
  bin.append(reinterpret_cast<const char*>(&x), 8);
  bin.push_back('\x07');
  bin += floats({0, 0, 1, 2.5f, -3.5f});
  auto b = parse_pcd(bin, "b.pcd");
  ASSERT_TRUE(b.ok()) << b.error();
  EXPECT_EQ(b->point(0), Eigen::Vector3f(1.5f, 2.5f, -3.5f));
}

TEST(Pcd, MalformedInputsAreClearErrors) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";
  struct Bad { std::string bytes, expect; };
  const std::vector<Bad> cases = {
      {head + "DATA binary\n" + floats({1, 2, 3, 4, 5}), "truncated"},
      {head + "DATA binary\n" + floats({1, 2, 3, 4, 5, 6, 7}), "header says POINTS 2"},
      {head + "DATA binary\n" + floats({1, 2, 3, NAN, 5, 6}), "non-finite point 1 at offset"},
      {head + "DATA ascii\n1 2 3\n", "truncated"},
      {head + "DATA ascii\n1 2 3\n4 5\n", "b.pcd:11: 2 values"},
      {head + "DATA ascii\n1 2 3\n4 5 x\n", "'x' is not a number"},
      {head + "DATA ascii\n1 2 3\n4 inf 6\n", "non-finite point 1"},
      {head + "DATA ascii\n1 2 3\n4 5 6\n7 8 9\n", "more points than"},
      {head + "DATA binary_compressed\n", "binary_compressed is not supported"},
      {"VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nDATA ascii\n1 2\n", "x, y and z"},
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\n", "SIZE lists 2 entries"},
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nPOINTS 2\nDATA ascii\n", "WIDTH*HEIGHT"},
      {"VERSION 0.7\nFIELDS x y z\n", "header ends before the DATA line"},
      // Found by fuzz_pcd (10M-input run): WIDTH*HEIGHT overflowed a signed 64-bit product (UBSan).
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 12465551246685567\nHEIGHT 655512466\n"
       "DATA ascii\n1 2 3\n", "WIDTH*HEIGHT = 12465551246685567*655512466 is too large"},
      // Found by fuzz_pcd: a header promising 10^9 points made the reader reserve 16 GB before reading.
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000000000\nHEIGHT 1\n"
       "POINTS 1000000000\nDATA ascii\n1 2 3\n", "truncated"},
      // Found by fuzz_pcd: a whitespace-only header line indexed an empty token list.
      {"VERSION 0.7\n \t \nFIELDS x y z\n", "header ends before the DATA line"},
      {"garbage\n", "unknown header keyword"},
  };
  for (const auto& c : cases) {
    auto r = parse_pcd(c.bytes, "b.pcd");
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_THAT(r.error(), HasSubstr("b.pcd"));
    EXPECT_THAT(r.error(), HasSubstr(c.expect));
  }
}

TEST(KittiBin, ReadsTheRealScan) {
  SEGMAP_REQUIRE_SHARED(kKittiBin);
  auto c = read_kitti_bin(test::shared_path(kKittiBin));
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c->size(), 115384u);  // per SOURCE.md
}

TEST(KittiBin, MisalignedAndNonFiniteAreErrorsWithOffsets) {
  auto a = parse_kitti_bin(floats({1, 2, 3, 0.5f, 4, 5}), "s.bin");
  ASSERT_FALSE(a.ok());
  EXPECT_THAT(a.error(), HasSubstr("s.bin: size 24 is not a multiple of 16"));
  EXPECT_THAT(a.error(), HasSubstr("offset 16"));
  auto b = parse_kitti_bin(floats({1, 2, 3, 0.5f, 4, INFINITY, 6, 0}), "s.bin");
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.error(), HasSubstr("non-finite point 1 at offset 16"));
}

TEST(KittiText, PosesTimesCalibAndLabels) {
  const auto dir = test::temp_dir("kitti_text");
  auto p = read_kitti_poses(write(dir, "poses.txt", "1 0 0 1 0 1 0 2 0 0 1 3\n\n1 0 0 4 0 1 0 5 0 0 1 6\n"));
  ASSERT_TRUE(p.ok()) << p.error();
  ASSERT_EQ(p->size(), 2u);
  EXPECT_EQ((*p)[1].translation(), Eigen::Vector3d(4, 5, 6));
  auto short_line = read_kitti_poses(write(dir, "bad.txt", "1 0 0 1 0 1 0 2 0 0 1 3\n1 0 0 4 0 1 0 5 0 0 1\n"));
  ASSERT_FALSE(short_line.ok());
  EXPECT_THAT(short_line.error(), HasSubstr("bad.txt:2: 11 numbers"));
  auto skew = read_kitti_poses(write(dir, "skew.txt", "2 0 0 1 0 1 0 2 0 0 1 3\n"));
  EXPECT_THAT(skew.error(), HasSubstr("skew.txt:1: rotation is not orthonormal"));
  auto nan = read_kitti_poses(write(dir, "nan.txt", "1 0 0 nan 0 1 0 2 0 0 1 3\n"));
  EXPECT_THAT(nan.error(), HasSubstr("nan.txt:1: non-finite"));
  auto t = read_kitti_times(write(dir, "times.txt", "0.0\n0.1\n0.05\n"));
  EXPECT_THAT(t.error(), HasSubstr("times.txt:3: time stamps go backwards"));
  auto c = read_kitti_calib(write(dir, "calib.txt", "P0: 1 2 3\nTr: 1 0 0 0 0 1 0 0 0 0 1 0\nbroken line\n"));
  EXPECT_THAT(c.error(), HasSubstr("calib.txt:3: expected 'key: values'"));

  uint32_t labels[3] = {10u | (7u << 16), 50u, 40u};
  const auto lpath = write(dir, "000000.label", std::string(reinterpret_cast<char*>(labels), 12));
  auto l = read_semantic_kitti_labels(lpath, 3);
  ASSERT_TRUE(l.ok()) << l.error();
  EXPECT_EQ(semantic_class((*l)[0]), 10);
  EXPECT_EQ(instance_id((*l)[0]), 7);
  EXPECT_THAT(read_semantic_kitti_labels(lpath, 4).error(), HasSubstr("holds 3 labels but the scan has 4"));
  // Found by fuzz_kitti: an empty label file for an empty scan (memcpy from null before).
  auto none = read_semantic_kitti_labels(write(dir, "e.label", ""), 0);
  ASSERT_TRUE(none.ok()) << none.error();
  EXPECT_TRUE(none->empty());
  const auto trunc = write(dir, "t.label", std::string(reinterpret_cast<char*>(labels), 10));
  EXPECT_THAT(read_semantic_kitti_labels(trunc, 3).error(), HasSubstr("truncated record at offset 8"));
}

TEST(KittiSequence, ObjectCalibOnRealData) {
  SEGMAP_REQUIRE_SHARED("data/kitti_object_6frames/training/calib/000001.txt");
  auto c = read_kitti_calib(test::shared_path("data/kitti_object_6frames/training/calib/000001.txt"));
  ASSERT_TRUE(c.ok()) << c.error();
  auto tr = calib_transform(*c, "Tr_velo_to_cam", "calib");
  ASSERT_TRUE(tr.ok()) << tr.error();
  // Velodyne x (forward) is camera z.
  EXPECT_NEAR(tr->linear()(2, 0), 0.9999, 1e-3);
  auto seq = open_kitti_sequence(test::shared_path("data/kitti_object_6frames/training"));
  ASSERT_TRUE(seq.ok()) << seq.error();
  EXPECT_EQ(seq->scan_files.size(), 6u);
  EXPECT_TRUE(seq->poses.empty());
}

TEST(KittiSequence, PosesAreConvertedToTheLidarFrameWithCalibTr) {
  const auto dir = test::temp_dir("kitti_seq");
  std::filesystem::create_directories(dir + "/velodyne");
  write(dir + "/velodyne", "000000.bin", floats({1, 2, 3, 0}));
  write(dir + "/velodyne", "000001.bin", floats({1, 2, 3, 0}));
  // Camera moves 1 m along its z (forward); Tr maps LiDAR x to camera z.
  write(dir, "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 1\n");
  write(dir, "calib.txt", "Tr: 0 -1 0 0 0 0 -1 0 1 0 0 0\n");
  write(dir, "times.txt", "0\n0.1\n");
  auto seq = open_kitti_sequence(dir);
  ASSERT_TRUE(seq.ok()) << seq.error();
  ASSERT_EQ(seq->poses.size(), 2u);
  EXPECT_TRUE(seq->poses[1].translation().isApprox(Eigen::Vector3d(1, 0, 0)));
  write(dir, "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_THAT(open_kitti_sequence(dir).error(), HasSubstr("1 poses for 2 scans"));
}

TEST(KittiSequence, LabelsForSomeScansOnlyAreAnErrorUnlessAskedFor) {
  const auto dir = test::temp_dir("kitti_partial");
  std::filesystem::create_directories(dir + "/velodyne");
  std::filesystem::create_directories(dir + "/labels");
  write(dir + "/velodyne", "000000.bin", floats({1, 2, 3, 0}));
  write(dir + "/velodyne", "000001.bin", floats({1, 2, 3, 0}));
  write(dir + "/labels", "000000.label", std::string(4, '\0'));
  EXPECT_THAT(open_kitti_sequence(dir).error(), HasSubstr("000001.label: missing"));
  auto seq = open_kitti_sequence(dir, /*partial_labels=*/true);
  ASSERT_TRUE(seq.ok()) << seq.error();
  ASSERT_EQ(seq->label_files.size(), 2u);
  EXPECT_THAT(seq->label_files[0], HasSubstr("labels/000000.label"));
  EXPECT_EQ(seq->label_files[1], "");
}

TEST(Tum, RoundTripAndErrors) {
  const auto dir = test::temp_dir("tum");
  std::vector<StampedPose> poses(3);
  for (int i = 0; i < 3; ++i) {
    poses[i].time = 0.1 * i;
    poses[i].pose.linear() = Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(0.1, 0.2, 1).normalized()).toRotationMatrix();
    poses[i].pose.translation() = Eigen::Vector3d(i, -2.0 * i, 0.5);
  }
  ASSERT_TRUE(write_tum_trajectory(dir + "/t.txt", poses).ok());
  auto back = read_tum_trajectory(dir + "/t.txt");
  ASSERT_TRUE(back.ok()) << back.error();
  ASSERT_EQ(back->size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE((*back)[i].pose.isApprox(poses[i].pose, 1e-6));
  EXPECT_THAT(read_tum_trajectory(write(dir, "b.txt", "# c\n0 1 2 3 0 0 0 2\n")).error(), HasSubstr("b.txt:2: quaternion norm"));
  EXPECT_THAT(read_tum_trajectory(write(dir, "c.txt", "0 1 2 3 0 0 0\n")).error(), HasSubstr("c.txt:1: 7 numbers"));
  std::vector<Eigen::Isometry3d> T = {poses[1].pose, poses[2].pose};
  ASSERT_TRUE(write_kitti_poses(dir + "/k.txt", T).ok());
  auto k = read_kitti_poses(dir + "/k.txt");
  ASSERT_TRUE(k.ok()) << k.error();
  EXPECT_TRUE((*k)[1].isApprox(T[1], 1e-6));
}

TEST(Ply, RoundTripWithColoursAndLabels) {
  const auto dir = test::temp_dir("ply");
  PlyPoints pts;
  pts.positions = {{1, 2, 3}, {-4, 5.5f, 6}};
  pts.colours = {colour_for_id(1), colour_for_id(2)};
  pts.labels = {1, 2};
  ASSERT_TRUE(write_ply(dir + "/p.ply", pts).ok());
  auto back = read_ply(dir + "/p.ply");
  ASSERT_TRUE(back.ok()) << back.error();
  EXPECT_EQ(back->positions, pts.positions);
  EXPECT_EQ(back->colours, pts.colours);
  EXPECT_EQ(back->labels, pts.labels);
  auto bytes = read_file(dir + "/p.ply");
  write(dir, "short.ply", bytes->substr(0, bytes->size() - 1));
  EXPECT_THAT(read_ply(dir + "/short.ply").error(), HasSubstr("header declares 2 vertices"));
  // A count that is no number is refused, and so is one so large that count x
  // record size wraps around to the file's size (16-byte records: x, y, z,
  // label; 2 + 2^60 of them "fill" 32 bytes), which would read past the end.
  PlyPoints labelled;
  labelled.positions = pts.positions;
  labelled.labels = pts.labels;
  ASSERT_TRUE(write_ply(dir + "/l.ply", labelled).ok());
  const auto lbytes = read_file(dir + "/l.ply");
  ASSERT_TRUE(read_ply(dir + "/l.ply").ok());
  auto with_count = [&](const std::string& count) {
    std::string b = *lbytes;
    const std::string two = "element vertex 2";
    return b.replace(b.find(two), two.size(), "element vertex " + count);
  };
  write(dir, "nan.ply", with_count("two"));
  EXPECT_THAT(read_ply(dir + "/nan.ply").error(), HasSubstr("vertex count 'two' is not a number"));
  for (const uint64_t n : {(uint64_t(1) << 60) + 2, ~uint64_t(0), uint64_t(3)}) {
    write(dir, "huge.ply", with_count(std::to_string(n)));
    EXPECT_THAT(read_ply(dir + "/huge.ply").error(), HasSubstr("header declares " + std::to_string(n) + " vertices")) << n;
  }
}

TEST(ScanSource, FolderOfPcdFilesAndUnknownFormats) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  auto src = open_scan_source({test::shared_path("data/mulls_demo_16scans/demo_data/pcd")});
  ASSERT_TRUE(src.ok()) << src.error();
  EXPECT_EQ(src->files.size(), 16u);
  EXPECT_THAT(load_scan("x.xyz").error(), HasSubstr("unknown scan format"));
  EXPECT_THAT(open_scan_source({"/nonexistent/a.pcd"}).error(), HasSubstr("no such scan file"));
}

// PLY as other tools write it: `format` ascii / binary_little_endian /
// binary_big_endian, x y z of type `xyz` ("float" or "double"), the intensity
// named `intensity_name` (empty: none) between other properties, and a face
// element after the vertices.
std::string ply_of(const PointCloud& c, const std::string& format, const std::string& xyz, const std::string& intensity_name) {
  std::string h = "ply\nformat " + format + " 1.0\ncomment written by the test\nelement vertex " + std::to_string(c.size()) +
                  "\nproperty uchar red\nproperty " + xyz + " x\nproperty " + xyz + " y\nproperty " + xyz + " z\n";
  if (!intensity_name.empty()) h += "property float " + intensity_name + "\n";
  h += "property ushort ring\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const bool big = format == "binary_big_endian";
  auto put = [&](const void* v, size_t n) {
    std::string b(static_cast<const char*>(v), n);
    if (big != (std::endian::native == std::endian::big)) std::reverse(b.begin(), b.end());
    h += b;
  };
  std::ostringstream text;
  text.precision(9);
  for (size_t i = 0; i < c.size(); ++i) {
    const uint8_t red = static_cast<uint8_t>(i);
    const uint16_t ring = static_cast<uint16_t>(i % 64);
    if (format == "ascii") {
      text << int(red) << ' ' << c.x[i] << ' ' << c.y[i] << ' ' << c.z[i];
      if (!intensity_name.empty()) text << ' ' << c.intensity[i];
      text << ' ' << ring << '\n';
      continue;
    }
    put(&red, 1);
    for (float v : {c.x[i], c.y[i], c.z[i]}) {
      if (xyz == "double") { const double d = v; put(&d, 8); } else { put(&v, 4); }
    }
    if (!intensity_name.empty()) put(&c.intensity[i], 4);
    put(&ring, 2);
  }
  if (format == "ascii") h += text.str() + "3 0 1 2\n";
  else h += std::string("\x03\0\0\0\0\x01\0\0\0\x02\0\0\0", 13);
  return h;
}

PointCloud random_cloud(std::mt19937& rng, size_t n) {
  std::uniform_real_distribution<float> u(-80, 80), w(0, 1);
  PointCloud c;
  for (size_t i = 0; i < n; ++i) c.push_back(u(rng), u(rng), 0.05f * u(rng), w(rng));
  return c;
}

void expect_same_points(const PointCloud& a, const PointCloud& b, bool intensity, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.x[i], b.x[i]) << what << " point " << i;
    ASSERT_EQ(a.y[i], b.y[i]) << what << " point " << i;
    ASSERT_EQ(a.z[i], b.z[i]) << what << " point " << i;
    ASSERT_EQ(intensity ? a.intensity[i] : 0.f, b.intensity[i]) << what << " point " << i;
  }
}

TEST(PlyScan, EveryFormatTypeAndLayoutReadsTheSamePoints) {
  std::mt19937 rng(11);
  std::vector<std::pair<std::string, PointCloud>> clouds;
  for (int k = 0; k < 5; ++k) clouds.push_back({"random cloud " + std::to_string(k), random_cloud(rng, 1 + rng() % 3000)});
  if (std::filesystem::exists(test::shared_path(kMulls))) {  // and a real scan when ../shared is there
    auto real = read_pcd(test::shared_path(kMulls));
    ASSERT_TRUE(real.ok()) << real.error();
    clouds.push_back({"MULLS scan 0", *real});
  }
  for (const auto& [what, cloud] : clouds)
    for (const char* format : {"ascii", "binary_little_endian", "binary_big_endian"})
      for (const char* xyz : {"float", "double"})
        for (const char* intensity : {"", "intensity", "scalar_Intensity", "reflectance"}) {
          const std::string label = what + ", " + format + ", " + xyz + ", intensity '" + intensity + "'";
          auto got = parse_ply_scan(ply_of(cloud, format, xyz, intensity), "test.ply");
          ASSERT_TRUE(got.ok()) << label << ": " << got.error();
          expect_same_points(cloud, *got, *intensity != 0, label);
        }
  // Through the scan loader, by extension, and found in a folder.
  const std::string dir = test::temp_dir("ply_scans");
  write(dir, "000000.ply", ply_of(clouds[0].second, "binary_little_endian", "float", "intensity"));
  auto scan = load_scan(dir + "/000000.ply");
  ASSERT_TRUE(scan.ok()) << scan.error();
  expect_same_points(clouds[0].second, *scan, true, "load_scan");
  auto src = open_scan_source({dir});
  ASSERT_TRUE(src.ok()) << src.error();
  EXPECT_EQ(src->files.size(), 1u);
}

TEST(PlyScan, BrokenFilesAreClearErrors) {
  std::mt19937 rng(12);
  const PointCloud c = random_cloud(rng, 100);
  const std::string good = ply_of(c, "binary_little_endian", "float", "intensity");
  const size_t body = good.find("end_header\n") + 11;
  // Truncated inside the vertices: the offset where the file ends.
  auto cut = parse_ply_scan(good.substr(0, body + 50 * 19), "cut.ply");
  ASSERT_FALSE(cut.ok());
  EXPECT_THAT(cut.error(), HasSubstr("cut.ply: header declares 100 vertices of 19 bytes from offset " + std::to_string(body)));
  EXPECT_THAT(cut.error(), HasSubstr("truncated"));
  // A count that would overflow the byte count.
  std::string huge = good;
  huge.replace(huge.find("vertex 100"), 10, "vertex 999999999999999999");
  EXPECT_THAT(parse_ply_scan(huge, "huge.ply").error(), HasSubstr("truncated"));
  const std::string ascii = ply_of(c, "ascii", "float", "");
  const size_t ascii_body = ascii.find("end_header\n") + 11;
  const size_t third_row = ascii.find('\n', ascii.find('\n', ascii_body) + 1) + 1;  // two whole rows
  EXPECT_THAT(parse_ply_scan(ascii.substr(0, third_row), "short.ply").error(),
              HasSubstr("short.ply: vertex 2 of 100 missing (the body ends)"));
  EXPECT_THAT(parse_ply_scan(ascii.substr(0, third_row + 2), "cut_row.ply").error(),
              HasSubstr("cut_row.ply: vertex 2 of 100: the row ends before property"));
  std::string bad_token = ascii;
  bad_token.replace(bad_token.find("end_header\n") + 11, 1, "x");
  EXPECT_THAT(parse_ply_scan(bad_token, "tok.ply").error(), HasSubstr("vertex 0, property 'red'"));
  // A non-finite coordinate, as in the PCD and KITTI readers.
  PointCloud with_nan = c;
  with_nan.y[7] = NAN;
  EXPECT_THAT(parse_ply_scan(ply_of(with_nan, "binary_big_endian", "double", ""), "nan.ply").error(),
              HasSubstr("nan.ply: non-finite point at vertex 7 (offset "));
  EXPECT_THAT(parse_ply_scan(ply_of(with_nan, "ascii", "float", ""), "nan_ascii.ply").error(),
              HasSubstr("nan_ascii.ply: non-finite point at vertex 7"));
  EXPECT_THAT(parse_ply_scan("solid cube\n", "stl.ply").error(), HasSubstr("not a PLY file"));
  EXPECT_THAT(parse_ply_scan("ply\nformat binary_middle_endian 1.0\nend_header\n", "f.ply").error(),
              HasSubstr("header line 2: unknown format 'binary_middle_endian'"));
  EXPECT_THAT(parse_ply_scan("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
                             "xy.ply").error(), HasSubstr("no x, y and z"));
  EXPECT_THAT(parse_ply_scan("ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int v\nelement vertex 1\n"
                             "property float x\nend_header\n", "mesh.ply").error(),
              HasSubstr("first PLY element is not 'vertex'"));
  EXPECT_THAT(parse_ply_scan("ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n", "h.ply").error(),
              HasSubstr("unknown property type 'half'"));
}

}  // namespace
}  // namespace segmap::io
