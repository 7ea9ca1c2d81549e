#!/usr/bin/env bash
# The command line's contract: --help everywhere, exit 2 with one line on
# misuse, and every command's outputs on simulated data (real data:
# cli_real_data.sh).
set -u
segmap=$1; src=$2; shared=$3
source "$(dirname "$0")/check.sh"
check 0 "top-level help" "$segmap" --help
check 2 "no command" "$segmap"
check 2 "unknown command" "$segmap" frobnicate
check 0 "segment --help" "$segmap" segment --help
check 2 "segment without inputs" "$segmap" segment
[[ $(echo "$LAST_OUT" | wc -l) -eq 1 ]] || { echo "FAIL: misuse must print one line: $LAST_OUT"; fail=1; }
check 2 "unknown option" "$segmap" segment x --nope
check 2 "bad frame range" "$segmap" segment "$src/config" --frames 5
check 2 "missing option value" "$segmap" segment x --ply
tmp=$(mktemp -d)
printf '[filter]\nmax_rnage_m = 3\n' > "$tmp/bad.toml"
check 2 "bad config key" "$segmap" segment x --config "$tmp/bad.toml"
echo "$LAST_OUT" | grep -q "bad.toml:2: filter.max_rnage_m: unknown key" || { echo "FAIL: config error text: $LAST_OUT"; fail=1; }
printf 'truncated' > "$tmp/000000.bin"
check 1 "corrupt scan" "$segmap" segment "$tmp/000000.bin"
echo "$LAST_OUT" | grep -q "000000.bin: size 9 is not a multiple of 16" || { echo "FAIL: scan error text: $LAST_OUT"; fail=1; }

check 0 "sim --help" "$segmap" sim --help
check 2 "sim without a route" "$segmap" sim --out "$tmp/x"
check 2 "sim with a bad route" "$segmap" sim --route loop:x --out "$tmp/x"
check 2 "sim with no robots" "$segmap" sim --route loop:40 --robots 0 --out "$tmp/x"
check 0 "sim two robots" "$segmap" sim --route loop:40 --frames 0:4 --robots 2 --threads 2 --out "$tmp/sim"
for r in 0 1; do
  n=$(ls "$tmp/sim/robot_$r/velodyne" | wc -l)
  [[ $n -eq 2 && -f $tmp/sim/robot_$r/odometry.txt && -f $tmp/sim/robot_$r/world.json ]] \
    || { echo "FAIL: robot_$r: $n scans or files missing"; fail=1; }
done
check 0 "segment reads the simulator's output" "$segmap" segment "$tmp/sim/robot_0" --quiet

check 2 "replay without robots" "$segmap" replay
check 2 "replay of a missing folder" "$segmap" replay "$tmp/nope"
check 0 "replay two robots with plots and a map" "$segmap" replay "$tmp/sim/robot_0" "$tmp/sim/robot_1" \
  --json "$tmp/replay.json" --out "$tmp/replay" --map-out "$tmp/map.bin" --plots "$tmp/plots"
[[ -s $tmp/plots/trajectories.png && -s $tmp/replay/robot_1_optimised.tum && -s $tmp/map.bin ]] \
  || { echo "FAIL: replay outputs missing"; fail=1; }
python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert len(d['robots']) == 2 and 'localizations' in d" \
  "$tmp/replay.json" || { echo "FAIL: replay JSON"; fail=1; }
printf '[odometry]\nsource = "icp"\n' > "$tmp/icp.toml"
check 0 "replay with ICP odometry" "$segmap" replay "$tmp/sim/robot_0" --config "$tmp/icp.toml" --out "$tmp/replay_icp"
head -c 100 "$tmp/map.bin" > "$tmp/cut.map"
check 1 "replay against a truncated map" "$segmap" replay "$tmp/sim/robot_0" --map-in "$tmp/cut.map" --out "$tmp/replay2"
echo "$LAST_OUT" | grep -q "cut.map: checksum mismatch" || { echo "FAIL: truncated map text: $LAST_OUT"; fail=1; }
check 2 "model without verb" "$segmap" model
check 0 "random model" "$segmap" model random --out "$tmp/m.bin" --descriptor 32 --calibrate "$tmp/sim/robot_0"
check 0 "model info" "$segmap" model info "$tmp/m.bin"
echo "$LAST_OUT" | grep -q "descriptor 32.*int8 encoder layers: yes" || { echo "FAIL: model info: $LAST_OUT"; fail=1; }
printf '[description]\ndescriptor = "cnn"\nmodel = "%s"\nint8 = true\n' "$tmp/m.bin" > "$tmp/cnn.toml"
check 0 "replay with the CNN descriptor" "$segmap" replay "$tmp/sim/robot_0" --config "$tmp/cnn.toml" --out "$tmp/replay_cnn" \
  --map-out "$tmp/cnn.map"
check 0 "reconstruct a CNN map" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m.bin" --ply "$tmp/rec.ply" --png "$tmp/rec.png"
points_of() { echo "$LAST_OUT" | sed -n 's/.* decoded into \([0-9]*\) points at decoder probability >= \([0-9.]*\) .*/\1 \2/p'; }
read -r n75 t75 <<< "$(points_of)"
head -c 3 "$tmp/rec.ply" | grep -q ply || { echo "FAIL: no reconstruction PLY"; fail=1; }
[[ -s $tmp/rec.png ]] || { echo "FAIL: no reconstruction PNG"; fail=1; }
[[ ! -e $tmp/rec.png.dat && ! -e $tmp/rec.png.gp ]] || { echo "FAIL: reconstruct left the plot's data beside the PNG"; fail=1; }
check 1 "reconstruct an eigen map" "$segmap" reconstruct "$tmp/map.bin" --model "$tmp/m.bin" --ply "$tmp/rec2.ply"
echo "$LAST_OUT" | grep -q "map.bin: its descriptors were made by eigen features, 7 values, not by $tmp/m.bin" \
  || { echo "FAIL: eigen map text: $LAST_OUT"; fail=1; }
check 0 "another random model" "$segmap" model random --out "$tmp/m2.bin" --descriptor 32 --seed 2
check 1 "reconstruct with another model" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m2.bin" --ply "$tmp/rec3.ply"
echo "$LAST_OUT" | grep -q "cnn.map: its descriptors were made by cnn, 32 values, model crc 0x[0-9a-f]\{8\}, 1 turn, not by $tmp/m2.bin" \
  || { echo "FAIL: other model text: $LAST_OUT"; fail=1; }
printf '[daemon]\nexport_threshold = 0.5\n' > "$tmp/low.toml"
check 0 "reconstruct at the config's export threshold" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m.bin" --ply "$tmp/rec5.ply" --config "$tmp/low.toml"
read -r n50 t50 <<< "$(points_of)"
check 0 "reconstruct with --threshold over the config's" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m.bin" --ply "$tmp/rec6.ply" --config "$tmp/low.toml" --threshold 0.75
read -r n75b t75b <<< "$(points_of)"
[[ $t75 == 0.75 && $t50 == 0.50 && $t75b == 0.75 && $n75b == "$n75" && $n50 -gt $n75 ]] \
  || { echo "FAIL: reconstruct thresholds: 0.75 -> '$n75 $t75', config 0.5 -> '$n50 $t50', --threshold 0.75 -> '$n75b $t75b'"; fail=1; }
check 2 "reconstruct with a threshold that is not a number" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m.bin" --ply "$tmp/rec4.ply" --threshold abc
echo "$LAST_OUT" | grep -q "segmap reconstruct: --threshold: expects a number in \[0, 1\], not 'abc' (see 'segmap reconstruct --help')" || { echo "FAIL: threshold text: $LAST_OUT"; fail=1; }
check 2 "reconstruct with a threshold above 1" "$segmap" reconstruct "$tmp/cnn.map" --model "$tmp/m.bin" --ply "$tmp/rec4.ply" --threshold 1.5
check 1 "replay against a map of another model" "$segmap" replay "$tmp/sim/robot_0" --map-in "$tmp/cnn.map" --out "$tmp/replay3"
expect_text "replay names both descriptors" "cnn.map: its descriptors were made by cnn, 32 values, model crc 0x[0-9a-f]\{8\}, 1 turn, this process describes with eigen features, 7 values"
printf '[description]\ndescriptor = "cnn"\nmodel = "%s"\n' "$tmp/absent.bin" > "$tmp/cnn_bad.toml"
check 1 "replay with a missing model" "$segmap" replay "$tmp/sim/robot_0" --config "$tmp/cnn_bad.toml" --out "$tmp/replay_cnn"
echo "$LAST_OUT" | grep -q "absent.bin: cannot open" || { echo "FAIL: missing model text: $LAST_OUT"; fail=1; }
head -c 1000 "$tmp/m.bin" > "$tmp/cut.bin"
check 1 "truncated model" "$segmap" model info "$tmp/cut.bin"
echo "$LAST_OUT" | grep -q "cut.bin: checksum mismatch" || { echo "FAIL: truncated model text: $LAST_OUT"; fail=1; }

check 2 "dataset without verb" "$segmap" dataset
check 1 "dataset of a folder without labels" "$segmap" dataset build "$tmp/replay" --out "$tmp/x.ds"
check 0 "dataset from the simulator" "$segmap" dataset build "$tmp/sim/robot_0" "$tmp/sim/robot_1" --out "$tmp/sim.ds"
check 0 "dataset info" "$segmap" dataset info "$tmp/sim.ds"
echo "$LAST_OUT" | grep -q "sim.ds: 2 runs" || { echo "FAIL: dataset info: $LAST_OUT"; fail=1; }
head -c 200 "$tmp/sim.ds" > "$tmp/cut.ds"
check 1 "truncated dataset" "$segmap" dataset info "$tmp/cut.ds"
echo "$LAST_OUT" | grep -q "cut.ds: checksum mismatch" || { echo "FAIL: truncated dataset text: $LAST_OUT"; fail=1; }
check 2 "standardize without a dataset" "$segmap" model standardize "$tmp/m.bin" --out "$tmp/ms.bin"
check 1 "standardize on a truncated dataset" "$segmap" model standardize "$tmp/m.bin" --on "$tmp/cut.ds" --out "$tmp/ms.bin"
echo "$LAST_OUT" | grep -q "cut.ds: checksum mismatch" || { echo "FAIL: standardize on a truncated dataset: $LAST_OUT"; fail=1; }
check 2 "standardize with a bad spread" "$segmap" model standardize "$tmp/m.bin" --on "$tmp/sim.ds" --spread most --out "$tmp/ms.bin"
echo "$LAST_OUT" | grep -q "spread must be within or all, not 'most'" || { echo "FAIL: bad spread text: $LAST_OUT"; fail=1; }
check 2 "standardize with bad classes" "$segmap" model standardize "$tmp/m.bin" --on "$tmp/sim.ds" --classes car --out "$tmp/ms.bin"
check 0 "standardize over all views" "$segmap" model standardize "$tmp/m.bin" --on "$tmp/sim.ds" --spread all --out "$tmp/ms.bin"
echo "$LAST_OUT" | grep -q "spread over all views" || { echo "FAIL: standardize over all views: $LAST_OUT"; fail=1; }
check 0 "standardize a model" "$segmap" model standardize "$tmp/m.bin" --on "$tmp/sim.ds" --out "$tmp/ms.bin"
echo "$LAST_OUT" | grep -q "spread within segment classes" || { echo "FAIL: standardize within classes: $LAST_OUT"; fail=1; }
check 0 "standardised model info" "$segmap" model info "$tmp/ms.bin"
echo "$LAST_OUT" | grep -q "int8 encoder layers: yes, standardised descriptor: yes" || { echo "FAIL: standardised model info: $LAST_OUT"; fail=1; }
check 2 "eval without a model" "$segmap" eval "$tmp/sim.ds"
check 0 "random model of 16 values" "$segmap" model random --out "$tmp/m16.bin" --descriptor 16
check 0 "eval on the two robots' dataset" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin,$tmp/m16.bin" \
  --ae "$tmp/m16.bin" --json "$tmp/eval.json" --plots "$tmp/evalplots" --train "$tmp/sim.ds"
python3 -c "
import json, sys
d = json.load(open(sys.argv[1]))
assert 0 <= d['auc']['segmap'] <= 1 and 0 <= d['auc']['eigen'] <= 1, d['auc']
assert d['auc_by_size']['32']['segmap'] == d['auc']['segmap'] and d['auc_by_size']['16']['ae'] == d['auc']['ae']
assert d['auc_by_size']['16']['segmap'] == d['auc']['ae'], d['auc_by_size']  # one file as SegMap-16 and as AE-16
assert set(d['reconstruction']) == {'16', '32'} and d['reconstruction']['16']['segmap'] == d['reconstruction']['16']['ae']
assert 'semantics_accuracy' in d and d['size']['descriptors_int8_bytes'] > 0 and d['size']['raw_clouds_bytes'] > 0
assert 0 <= d['auc']['eigen_within_classes'] <= 1 and 'auc_gain_over_eigen_within_classes' in d, d['auc']
# The threshold sweep: its 0.75 row is the headline; a higher threshold decodes
# a subset of the voxels, so it can never cover more of the original.
t = d['reconstruction_threshold']
for kind, size in (('segmap', '32'), ('ae', '16')):
    rows = d['reconstruction_by_threshold'][kind]
    assert [r['threshold'] for r in rows] == sorted(r['threshold'] for r in rows) and len(rows) > 5, rows
    at = [r for r in rows if r['threshold'] == t]
    assert len(at) == 1 and at[0]['score'] == d['reconstruction'][size][kind], (at, d['reconstruction'])
    covered = [r['original_covered'] for r in rows]
    assert all(a >= b for a, b in zip(covered, covered[1:])), covered
    assert all(abs(r['score'] - (r['original_covered'] + r['decoded_supported']) / 2) < 1e-5 for r in rows), rows  # 6 digits in the JSON
" "$tmp/eval.json" || { echo "FAIL: eval JSON"; fail=1; }
check 0 "eval with descriptors the mean over 3 turns" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin" --turns 3 \
  --json "$tmp/eval3.json"
python3 -c "
import json, sys
d = json.load(open(sys.argv[1])); e = json.load(open(sys.argv[2]))
assert d['turns'] == 3 and e['turns'] == 1, (d['turns'], e['turns'])
assert d['auc']['eigen'] == e['auc']['eigen'] and d['auc']['segmap'] != e['auc']['segmap'], (d['auc'], e['auc'])
" "$tmp/eval3.json" "$tmp/eval.json" || { echo "FAIL: eval --turns JSON"; fail=1; }
check 2 "eval with --turns 0" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin" --turns 0
echo "$LAST_OUT" | grep -q "segmap eval: --turns: expects an integer in \[1, 32\], not '0'" || { echo "FAIL: --turns text: $LAST_OUT"; fail=1; }
check 2 "eval with --reconstruction-views x" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin" --reconstruction-views x
echo "$LAST_OUT" | grep -q "segmap eval: --reconstruction-views: expects an integer >= 1, not 'x'" || { echo "FAIL: --reconstruction-views text: $LAST_OUT"; fail=1; }
check 1 "eval with a missing training set" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin" --train "$tmp/absent.ds"
echo "$LAST_OUT" | grep -q "absent.ds: cannot open" || { echo "FAIL: missing training set text: $LAST_OUT"; fail=1; }
mv "$tmp/sim" "$tmp/sim_moved"
check 0 "eval of a dataset whose scans are gone" "$segmap" eval "$tmp/sim.ds" --model "$tmp/m.bin" --json "$tmp/eval2.json"
echo "$LAST_OUT" | grep -q "robot_0/velodyne is gone: raw cloud size not measured" || { echo "FAIL: gone scans text: $LAST_OUT"; fail=1; }
python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert str(d['size']['raw_clouds_bytes']).startswith('not measured: ')" \
  "$tmp/eval2.json" || { echo "FAIL: gone scans JSON"; fail=1; }
mv "$tmp/sim_moved" "$tmp/sim"
[[ -s $tmp/evalplots/roc.png && -s $tmp/evalplots/neighbours_vs_completeness.png ]] || { echo "FAIL: eval plots"; fail=1; }
check 1 "eval without correspondences" "$segmap" eval "$tmp/sim/robot_0" --model "$tmp/m.bin"
echo "$LAST_OUT" | grep -q "no ground-truth correspondences" || { echo "FAIL: eval text: $LAST_OUT"; fail=1; }
check 0 "eval-real --help" "$segmap" eval-real --help
check 2 "eval-real without a model" "$segmap" eval-real "$tmp"
check 2 "eval-real with --turns 1,x" "$segmap" eval-real "$tmp" --model "$tmp/m.bin" --turns 1,x
echo "$LAST_OUT" | grep -q "turns expects a comma-separated list of integers in \[1, 32\]" || { echo "FAIL: eval-real --turns text: $LAST_OUT"; fail=1; }
check 1 "eval-real of a folder without scans" "$segmap" eval-real "$src/config" --model "$tmp/m.bin"
echo "$LAST_OUT" | grep -q "config: holds no a/ and b/, label_2/, velodyne/, .bin or .pcd scans" || { echo "FAIL: eval-real folder text: $LAST_OUT"; fail=1; }
check 0 "compare-scans --help" "$segmap" compare-scans --help
check 2 "compare-scans of one set" "$segmap" compare-scans "$tmp/sim/robot_0"
check 0 "train --help" "$segmap" train --help
check 2 "train without --out" "$segmap" train "$tmp/sim.ds"
if [[ -x "$(dirname "$segmap")/segmap-train" ]]; then
  check 1 "train on too small a dataset" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --epochs 1
  echo "$LAST_OUT" | grep -q "need at least one batch" || { echo "FAIL: small dataset text: $LAST_OUT"; fail=1; }
  check 2 "train with a bad number" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --epochs x
  check 2 "train --decoder-of without decoder epochs" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --decoder-of "$tmp/m.bin"
  echo "$LAST_OUT" | grep -q "needs --decoder-epochs" || { echo "FAIL: decoder-of text: $LAST_OUT"; fail=1; }
  check 2 "train with a decoder rate of 0" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --decoder-epochs 1 --decoder-learning-rate 0
  check 2 "train with a decoder gamma of 1" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --decoder-epochs 1 --decoder-gamma 1
  echo "$LAST_OUT" | grep -q "gamma" || { echo "FAIL: decoder gamma text: $LAST_OUT"; fail=1; }
  check 1 "train --decoder-of a missing model" "$segmap" train "$tmp/sim.ds" --out "$tmp/train" --decoder-epochs 1 --decoder-of "$tmp/absent.bin"
  echo "$LAST_OUT" | grep -q "absent.bin" || { echo "FAIL: missing model text: $LAST_OUT"; fail=1; }
else
  check 1 "train without the trainer built" "$segmap" train "$tmp/sim.ds" --out "$tmp/train"
  echo "$LAST_OUT" | grep -q "install-deps --train" || { echo "FAIL: no-trainer text: $LAST_OUT"; fail=1; }
fi

rm -rf "$tmp"
exit $fail
