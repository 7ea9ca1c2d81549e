// Writes a ROS 2 MCAP recording of simulated robots (segmap sim folders: KITTI
// layout, identity calib) with the MCAP authors' writer (@mcap/core) and CDR
// encoder (@foxglove/cdr), lz4 chunks by the LZ4 authors' lz4 and zstd ones by
// zstd compiled to wasm (@bokuweb/zstd-wasm), so that segmap's reader is tested against files it
// did not write itself. Test tool only; never part of the product.
//
//   node write_recording.mjs --out FILE [--compression lz4|zstd|none] [--chunk-size BYTES]
//        [--tf] [--organised] [--truth] [--odometry-every K] [--distractor] [--big-endian]
//        --robot DIR[=NAMESPACE] ...
//
// Per robot (topics under NAMESPACE, "" for the root):
//   velodyne_points  sensor_msgs/msg/PointCloud2, one per scan, stamped with times.txt
//                    (x y z intensity float32, ring uint16, time float32: the velodyne
//                    driver's layout; --organised: float64 x y z in rows with NaN holes)
//   odom             nav_msgs/msg/Odometry odom -> base_link from odometry.txt (else
//                    poses.txt), every K-th scan; --tf: on /tf instead, and the LiDAR's
//                    mounting base_link -> velodyne on /tf_static
//   ground_truth     nav_msgs/msg/Odometry of poses.txt (--truth)
// --distractor adds /rosout (rcl_interfaces/msg/Log) messages; --big-endian writes every
// message as big-endian CDR and the clouds' points big-endian (is_bigendian).
import fs from "node:fs";
import path from "node:path";
import { McapWriter } from "@mcap/core";
import { CdrWriter, EncapsulationKind } from "@foxglove/cdr";
import { execFileSync } from "node:child_process";
import { init as zstdInit, compress as zstdCompress } from "@bokuweb/zstd-wasm";

const args = process.argv.slice(2);
const opt = { compression: "lz4", chunkSize: 1 << 20, robots: [], tf: false, organised: false, truth: false, every: 1, distractor: false, bigEndian: false };
for (let i = 0; i < args.length; ++i) {
  const a = args[i];
  if (a === "--out") opt.out = args[++i];
  else if (a === "--compression") opt.compression = args[++i];
  else if (a === "--chunk-size") opt.chunkSize = Number(args[++i]);
  else if (a === "--robot") opt.robots.push(args[++i]);
  else if (a === "--tf") opt.tf = true;
  else if (a === "--organised") opt.organised = true;
  else if (a === "--truth") opt.truth = true;
  else if (a === "--odometry-every") opt.every = Number(args[++i]);
  else if (a === "--distractor") opt.distractor = true;
  else if (a === "--big-endian") opt.bigEndian = true;
  else { console.error(`write_recording: unknown argument ${a}`); process.exit(2); }
}
if (!opt.out || opt.robots.length === 0) { console.error("write_recording: --out FILE and --robot DIR are required"); process.exit(2); }

// The LiDAR's mounting on the robot (with --tf): 0.3 m ahead, 1.2 m up, yawed 2 degrees.
const yaw = (2 * Math.PI) / 180;
const MOUNT = [
  [Math.cos(yaw), -Math.sin(yaw), 0, 0.3],
  [Math.sin(yaw), Math.cos(yaw), 0, 0.0],
  [0, 0, 1, 1.2],
];

function readPoses(file) {
  if (!fs.existsSync(file)) return null;
  return fs.readFileSync(file, "utf8").trim().split("\n").map((line) => {
    const v = line.trim().split(/\s+/).map(Number);
    return [v.slice(0, 4), v.slice(4, 8), v.slice(8, 12)];
  });
}

function multiply(a, b) {  // 3x4 rigid transforms
  const out = [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]];
  for (let r = 0; r < 3; ++r) {
    for (let c = 0; c < 4; ++c) {
      let s = c === 3 ? a[r][3] : 0;
      for (let k = 0; k < 3; ++k) s += a[r][k] * b[k][c];
      out[r][c] = s;
    }
  }
  return out;
}

function inverse(a) {
  const out = [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]];
  for (let r = 0; r < 3; ++r) for (let c = 0; c < 3; ++c) out[r][c] = a[c][r];
  for (let r = 0; r < 3; ++r) out[r][3] = -(out[r][0] * a[0][3] + out[r][1] * a[1][3] + out[r][2] * a[2][3]);
  return out;
}

function quaternion(m) {  // [x, y, z, w] of a rotation matrix
  const t = m[0][0] + m[1][1] + m[2][2];
  let x, y, z, w;
  if (t > 0) {
    const s = Math.sqrt(t + 1) * 2;
    w = 0.25 * s; x = (m[2][1] - m[1][2]) / s; y = (m[0][2] - m[2][0]) / s; z = (m[1][0] - m[0][1]) / s;
  } else if (m[0][0] > m[1][1] && m[0][0] > m[2][2]) {
    const s = Math.sqrt(1 + m[0][0] - m[1][1] - m[2][2]) * 2;
    w = (m[2][1] - m[1][2]) / s; x = 0.25 * s; y = (m[0][1] + m[1][0]) / s; z = (m[0][2] + m[2][0]) / s;
  } else if (m[1][1] > m[2][2]) {
    const s = Math.sqrt(1 + m[1][1] - m[0][0] - m[2][2]) * 2;
    w = (m[0][2] - m[2][0]) / s; x = (m[0][1] + m[1][0]) / s; y = 0.25 * s; z = (m[1][2] + m[2][1]) / s;
  } else {
    const s = Math.sqrt(1 + m[2][2] - m[0][0] - m[1][1]) * 2;
    w = (m[1][0] - m[0][1]) / s; x = (m[0][2] + m[2][0]) / s; y = (m[1][2] + m[2][1]) / s; z = 0.25 * s;
  }
  return [x, y, z, w];
}

function cdrWriter() {
  return new CdrWriter({ kind: opt.bigEndian ? EncapsulationKind.CDR_BE : EncapsulationKind.CDR_LE });
}

function stamp(seconds) {
  let sec = Math.floor(seconds);
  let nsec = Math.round((seconds - sec) * 1e9);
  if (nsec >= 1e9) { sec += 1; nsec -= 1e9; }
  return { sec, nsec, ns: BigInt(sec) * 1000000000n + BigInt(nsec) };
}

function header(w, st, frame) {
  w.int32(st.sec);
  w.uint32(st.nsec);
  w.string(frame);
}

function pose(w, T) {
  for (let r = 0; r < 3; ++r) w.float64(T[r][3]);
  for (const q of quaternion(T)) w.float64(q);
}

function odometryMessage(st, T, child) {
  const w = cdrWriter();
  header(w, st, "odom");
  w.string(child);
  pose(w, T);
  w.float64Array(new Float64Array(36), false);
  for (let i = 0; i < 6; ++i) w.float64(0);
  w.float64Array(new Float64Array(36), false);
  return w.data;
}

function tfMessage(transforms) {  // [{st, parent, child, T}]
  const w = cdrWriter();
  w.sequenceLength(transforms.length);
  for (const t of transforms) {
    header(w, t.st, t.parent);
    w.string(t.child);
    pose(w, t.T);
  }
  return w.data;
}

const FLOAT32 = 7, FLOAT64 = 8, UINT16 = 4;

function cloudMessage(st, bin, cloudFrame) {
  const n = bin.length / 16;
  const src = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
  let fields, pointStep, width, height, data;
  if (!opt.organised) {
    fields = [["x", 0, FLOAT32], ["y", 4, FLOAT32], ["z", 8, FLOAT32], ["intensity", 12, FLOAT32], ["ring", 16, UINT16], ["time", 18, FLOAT32]];
    pointStep = 22; width = n; height = 1;
    data = new Uint8Array(n * pointStep);
    const dst = new DataView(data.buffer);
    for (let i = 0; i < n; ++i) {
      const le = !opt.bigEndian;
      for (let k = 0; k < 4; ++k) dst.setFloat32(i * pointStep + 4 * k, src.getFloat32(16 * i + 4 * k, true), le);
      dst.setUint16(i * pointStep + 16, i % 64, le);
      dst.setFloat32(i * pointStep + 18, (i / n) * 0.1, le);
    }
  } else {
    // Rows of 512 slots; every 7th slot a hole (NaN), as a driver's organised cloud.
    fields = [["intensity", 24, FLOAT32], ["x", 0, FLOAT64], ["y", 8, FLOAT64], ["z", 16, FLOAT64]];
    pointStep = 32; width = 512;
    const slots = [];
    for (let i = 0; i < n; ) slots.push(slots.length % 7 === 6 ? -1 : i++);
    height = Math.ceil(slots.length / width);
    data = new Uint8Array(height * width * pointStep);
    const dst = new DataView(data.buffer);
    for (let s = 0; s < height * width; ++s) {
      const i = s < slots.length ? slots[s] : -1;
      const le = !opt.bigEndian;
      for (let k = 0; k < 3; ++k) dst.setFloat64(s * pointStep + 8 * k, i < 0 ? NaN : src.getFloat32(16 * i + 4 * k, true), le);
      dst.setFloat32(s * pointStep + 24, i < 0 ? 0 : src.getFloat32(16 * i + 12, true), le);
    }
  }
  const w = cdrWriter();
  header(w, st, cloudFrame);
  w.uint32(height);
  w.uint32(width);
  w.sequenceLength(fields.length);
  for (const [name, offset, datatype] of fields) {
    w.string(name);
    w.uint32(offset);
    w.uint8(datatype);
    w.uint32(1);
  }
  w.uint8(opt.bigEndian ? 1 : 0);  // is_bigendian
  w.uint32(pointStep);
  w.uint32(pointStep * width);
  w.uint8Array(data, true);
  w.uint8(opt.organised ? 0 : 1);  // is_dense
  return w.data;
}

class FileWritable {
  constructor(file) { this.fd = fs.openSync(file, "w"); this.bytes = 0n; }
  async write(buffer) { fs.writeSync(this.fd, buffer); this.bytes += BigInt(buffer.byteLength); }
  position() { return this.bytes; }
  close() { fs.closeSync(this.fd); }
}

await zstdInit();
const compressChunk = {
  // The LZ4 authors' own frame writer (Debian's lz4): lz4js writes frames that liblz4 rejects.
  lz4: (chunk) => ({ compression: "lz4", compressedData: new Uint8Array(execFileSync("lz4", ["-c", "-q"], { input: chunk, maxBuffer: 1 << 30 })) }),
  zstd: (chunk) => ({ compression: "zstd", compressedData: zstdCompress(chunk, 3) }),
  none: undefined,
}[opt.compression];
if (!(opt.compression in { lz4: 1, zstd: 1, none: 1 })) { console.error(`write_recording: --compression ${opt.compression}`); process.exit(2); }

const file = new FileWritable(opt.out);
const writer = new McapWriter({ writable: file, chunkSize: opt.chunkSize, compressChunk });
await writer.start({ profile: "ros2", library: "segmap tests/recordings (@mcap/core)" });
const schema = async (name, text) => writer.registerSchema({ name, encoding: "ros2msg", data: new TextEncoder().encode(text) });
const cloudSchema = await schema("sensor_msgs/msg/PointCloud2",
  "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n");
const odomSchema = await schema("nav_msgs/msg/Odometry",
  "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n");
const tfSchema = await schema("tf2_msgs/msg/TFMessage", "geometry_msgs/TransformStamped[] transforms\n");
const logSchema = await schema("rcl_interfaces/msg/Log", "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n");
const channel = async (topic, schemaId) => writer.registerChannel({ topic, schemaId, messageEncoding: "cdr", metadata: new Map() });

// Every robot's messages, merged by time as a recorder would log them.
const events = [];
let tfChannel, tfStaticChannel, logChannel;
if (opt.tf) {
  tfChannel = await channel("/tf", tfSchema);
  tfStaticChannel = await channel("/tf_static", tfSchema);
}
if (opt.distractor) logChannel = await channel("/rosout", logSchema);
for (const spec of opt.robots) {
  const [dir, nsGiven] = spec.split("=");
  const ns = nsGiven ?? "";
  const t = (name) => `${ns}/${name}`;
  const bins = fs.readdirSync(path.join(dir, "velodyne")).filter((f) => f.endsWith(".bin")).sort();
  const times = fs.readFileSync(path.join(dir, "times.txt"), "utf8").trim().split("\n").map(Number);
  const truth = readPoses(path.join(dir, "poses.txt"));
  const odometry = readPoses(path.join(dir, "odometry.txt")) ?? truth;
  const frame = ns ? `${ns.slice(1)}/base_link` : "base_link";
  const cloudFrame = ns ? `${ns.slice(1)}/velodyne` : "velodyne";
  const clouds = await channel(t("velodyne_points"), cloudSchema);
  const odom = opt.tf ? null : await channel(t("odom"), odomSchema);
  const gt = opt.truth ? await channel(t("ground_truth"), odomSchema) : null;
  if (opt.tf) {
    const st = stamp(times[0]);
    events.push({ ns: st.ns - 1n, channelId: tfStaticChannel, data: () => tfMessage([{ st, parent: frame, child: cloudFrame, T: MOUNT }]) });
  }
  for (let i = 0; i < bins.length; ++i) {
    const st = stamp(times[i]);
    events.push({ ns: st.ns, channelId: clouds, data: () => cloudMessage(st, fs.readFileSync(path.join(dir, "velodyne", bins[i])), cloudFrame) });
    if (i % opt.every === 0 || i === bins.length - 1) {
      if (opt.tf) {
        const T = multiply(odometry[i], inverse(MOUNT));
        events.push({ ns: st.ns, channelId: tfChannel, data: () => tfMessage([{ st, parent: "odom", child: frame, T }]) });
      } else {
        events.push({ ns: st.ns, channelId: odom, data: () => odometryMessage(st, odometry[i], cloudFrame) });
      }
    }
    if (gt !== null) events.push({ ns: st.ns, channelId: gt, data: () => odometryMessage(st, truth[i], cloudFrame) });
    if (logChannel !== undefined && i % 5 === 0) {
      events.push({ ns: st.ns, channelId: logChannel, data: () => {
        const w = cdrWriter();
        w.int32(st.sec); w.uint32(st.nsec); w.uint8(20); w.string("sim"); w.string(`scan ${i}`); w.string("sim.cpp"); w.string("step"); w.uint32(1);
        return w.data;
      } });
    }
  }
}
events.sort((a, b) => (a.ns < b.ns ? -1 : a.ns > b.ns ? 1 : 0));
let sequence = 0;
for (const e of events) {
  await writer.addMessage({ channelId: e.channelId, sequence: sequence++, logTime: e.ns, publishTime: e.ns, data: e.data() });
}
await writer.end();
file.close();
