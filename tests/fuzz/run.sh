#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs every libFuzzer target of a -DCUTAWAY_FUZZ=ON build for a bounded time, from seed corpora
# made of the packaged files the tests already use (Debian's nibabel, ITK examples, pydicom,
# PROTOCOL.md's examples, the example scenes), after replaying the committed regression inputs
# (tests/fuzz/regressions/TARGET/). Prints a table, writes JSON, keeps crashers in OUT.
#   tests/fuzz/run.sh BUILD_DIR SECONDS [OUT_DIR]     (OUT_DIR default: out/fuzz; FUZZ_TARGETS="nrrd dicom" picks)
# FUZZ_CORPUS=DIR keeps the corpora there. Long runs: FUZZ_JOBS=N runs N processes per target on one shared corpus, and FUZZ_RUNS=R stops
# them after R executions in all (R/N each; SECONDS still bounds each). The readers' scratch files
# FUZZ_MAX_LEN bounds an input (default 1 MiB; the long runs used 64 KiB); FUZZ_TIMEOUT, one input's seconds (default 10; more on a loaded machine). The readers' files
# go to /dev/shm where it is writable (a disk's page faults made them 5 to 7 times slower).
# Exit 1 when a regression input or a new input crashes a target.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
build=$(cd "${1:?usage: run.sh BUILD_DIR SECONDS [OUT_DIR]}" && pwd)
seconds=${2:?usage: run.sh BUILD_DIR SECONDS [OUT_DIR]}
out=${3:-$root/out/fuzz}
out=$(mkdir -p "$out" && cd "$out" && pwd)
jobs=${FUZZ_JOBS:-1}
[ -w /dev/shm ] && export TMPDIR=${FUZZ_TMPDIR:-/dev/shm}
# The corpora: a temporary folder, or FUZZ_CORPUS (kept, and grown by each run: a long run on
# another machine can start from it).
if [ -n "${FUZZ_CORPUS:-}" ]; then
  work=$(mkdir -p "$FUZZ_CORPUS" && cd "$FUZZ_CORPUS" && pwd)
else
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
seed() {  # seed TARGET FILE...: copies the files (at most 1 MiB each) into TARGET's corpus
  local t=$1; shift
  mkdir -p "$work/$t"
  for f in "$@"; do [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 1048576 ] && cp "$f" "$work/$t/"; done
  return 0
}
nib=/usr/lib/python3/dist-packages/nibabel/tests/data
itk=/usr/share/doc/insighttoolkit5-examples/examples/Data
dcm=/usr/lib/python3/dist-packages/pydicom/data/test_files
seed nifti "$nib"/anatomical.nii "$nib"/functional.nii "$nib"/reoriented_anat_moved.nii "$nib"/resampled_anat_moved.nii
seed niftigz "$nib"/example4d.nii.gz "$nib"/example_nifti2.nii.gz "$nib"/standard.nii.gz
mkdir -p "$work/nrrd"
{ printf 'NRRD0004\ntype: unsigned char\ndimension: 3\nsizes: 4 3 2\nspacings: 1 1 2\nencoding: raw\n\n'; head -c 24 /dev/zero; } >"$work/nrrd/raw.nrrd"
{ printf 'NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nspace: left-posterior-superior\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (0,0,0)\nencoding: gzip\n\n'; head -c 16 /dev/zero | gzip -c; } >"$work/nrrd/gzip.nrrd"
{ printf 'NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nencoding: ascii\n\n1.5 -2\n'; } >"$work/nrrd/ascii.nrrd"
seed metaimage "$itk"/BrainProtonDensity3Slices.mha "$itk"/*.mha
seed dicom "$dcm"/CT_small.dcm "$dcm"/MR_small.dcm "$dcm"/MR_small_RLE.dcm "$dcm"/MR_small_bigendian.dcm "$dcm"/JPEG2000.dcm \
  "$dcm"/MR_truncated.dcm "$dcm"/emri_small.dcm
seed scene "$root"/protocol/examples/*.json
mkdir -p "$work/dat" "$work/session" "$work/frame_header" "$work/multipart" "$work/names"
printf 'ObjectFileName: input.raw\nResolution: 4 3 2\nSliceThickness: 1 1 2\nFormat: UCHAR\n\0%s' "$(head -c 24 /dev/zero | tr '\0' 'a')" \
  >"$work/dat/uchar.dat"
printf 'ObjectFileName: input.raw\nResolution: 2 2 2\nSliceThickness: 0.5 0.5 1\nFormat: USHORT\n\0%s' "0123456789abcdef" \
  >"$work/dat/ushort.dat"
# Every request example of PROTOCOL.md, one per file and all in one session.
grep -E '^\{"id": ' "$root/protocol/PROTOCOL.md" >"$work/session/all.txt"
n=0; while IFS= read -r line; do printf '%s\n' "$line" >"$work/session/r$n.txt"; n=$((n + 1)); done <"$work/session/all.txt"
printf '%s\n' '{"id": 1, "type": "open_volume", "name": "phantom:24"}' '{"id": 2, "type": "size", "width": 32, "height": 32}' \
  '{"id": 3, "type": "cut", "cut": {"slabs": {"axis": "z", "count": 3}}}' '{"id": 4, "type": "layout", "layout": {"progress": 1}}' \
  '{"id": 5, "type": "orbit", "azimuth": 10, "elevation": 5}' '{"id": 6, "type": "get_scene"}' >"$work/session/scene.txt"
# The inputs that ended b064a11: an unknown type cut inside a character, and 150,000 levels of nesting.
printf '{"id":1,"type":"%s\xc3\xa9"}\n' "$(printf 'a%.0s' $(seq 63))" >"$work/session/utf8_cut.txt"
/usr/bin/python3 -c 'import sys; sys.stdout.write("{\"id\":1,\"type\":\"camera\",\"camera\":{\"x\":" + "[" * 150000 + "]" * 150000 + "}}\n")' \
  >"$work/session/nesting.txt"
# File names and header strings: UTF-8, Latin-1, ill-formed and control bytes.
printf 'caf\xe9\nencoding: \xff\xfe\n' >"$work/names/latin1.txt"
printf 'caf\xc3\xa9 \xe2\x82\xac\nsizes: 2 2 2\n' >"$work/names/utf8.txt"
printf '%%s\n\x01\x7f\xc3' '%%2e%%2e' >"$work/names/odd.txt"
/usr/bin/python3 - "$work/frame_header/frame.bin" <<'PY'
import struct, sys
open(sys.argv[1], "wb").write(struct.pack("<4sHHQqQIIIIHHBB10x", b"CAWF", 1, 3, 7, 42, 123456, 10, 20, 30, 40, 640, 480, 92, 100))
PY
printf 'multipart/related; type="application/dicom"; boundary=XyZ\n--XyZ\r\nContent-Type: application/dicom\r\n\r\nDICM....\r\n--XyZ\r\nContent-Type: application/dicom\r\n\r\n\r\n--XyZ--\r\n' \
  >"$work/multipart/two.txt"
printf '%-14s %12s %8s %10s %8s %s\n' target executions seconds "execs/s" corpus result
json="["
status=0
# The innermost frame of a crash report that is neither the sanitizer's, libFuzzer's, the C
# library's nor the C++ library's: "gdcm" when it is GDCM's, else the function's name.
innermost() {
  grep -E '^ +#[0-9]+ 0x[0-9a-f]+ in ' "$1" | sed -E 's/^ +#[0-9]+ 0x[0-9a-f]+ in //' |
    grep -vE '^(__sanitizer|__asan|__lsan|__ubsan|__interceptor|__libc|__GI_|__pthread|__assert|__strlen|__mem|fuzzer::|std::|operator new|raise|abort|malloc|calloc|realloc|memcpy|memmove|memset|strlen) ?' |
    head -1 | awk '{ print ($1 ~ /^gdcm::/ || $0 ~ /^(bool|void|std::istream&|unsigned|int|char) gdcm::/) ? "gdcm" : $1 }'
}
for t in ${FUZZ_TARGETS:-session names scene frame_header multipart nifti niftigz nrrd metaimage dat dicom}; do
  bin="$build/tests/fuzz/fuzz_$t"
  [ -x "$bin" ] || { echo "fuzz: $bin is missing (build with -DCUTAWAY_FUZZ=ON)" >&2; status=1; continue; }
  result=ok
  reg="$root/tests/fuzz/regressions/$t"
  if [ -d "$reg" ] && [ -n "$(ls -A "$reg")" ]; then
    "$bin" -runs=0 -malloc_limit_mb=512 "$reg"/* >"$out/$t.regressions.log" 2>&1 || { result="regression crashed"; status=1; }
  fi
  mkdir -p "$work/$t" "$out/crashes/$t"
  start=$(date +%s.%N)
  # GDCM allocates what some malformed headers declare, and some of its fallback readers and
  # codecs assert or fault on crafted files (docs/RELIABILITY.md, known and open): the DICOM target
  # runs in fork mode, going on past them, and every input it kept is replayed below. A failure
  # whose innermost frame of real code is GDCM's counts as GDCM's (by kind: allocation, other);
  # any other fails the run.
  extra=()
  if [ "$t" = dicom ]; then
    extra=(-fork="$jobs" -ignore_ooms=1 -ignore_crashes=1)
  elif [ "$jobs" -gt 1 ]; then
    extra=(-jobs="$jobs" -workers="$jobs")
  fi
  [ -n "${FUZZ_RUNS:-}" ] && extra+=(-runs=$((FUZZ_RUNS / jobs)))
  [ -f "$root/tests/fuzz/$t.dict" ] && extra+=(-dict="$root/tests/fuzz/$t.dict")
  rm -rf "$out/$t.jobs" && mkdir -p "$out/$t.jobs"
  (cd "$out/$t.jobs" && ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=0 UBSAN_OPTIONS=print_stacktrace=1 \
    "$bin" "${extra[@]}" -max_total_time="$seconds" -timeout="${FUZZ_TIMEOUT:-10}" -rss_limit_mb=3072 -malloc_limit_mb=512 -max_len="${FUZZ_MAX_LEN:-1048576}" \
      -print_final_stats=1 -artifact_prefix="$out/crashes/$t/" "$work/$t" >"$out/$t.log" 2>&1) && rc=0 || rc=$?
  # In fork mode libFuzzer exits with the status of its last child, an ignored GDCM failure
  # included: there a run that finished ("INFO: exiting") is judged by replaying what it kept.
  [ "$t" = dicom ] && grep -q '^INFO: exiting: ' "$out/$t.log" && rc=0
  [ "$rc" = 0 ] || { result="CRASH (see $out/crashes/$t)"; status=1; }
  # With -jobs each process logs to fuzz-K.log in its folder: those are counted.
  logs=("$out/$t.log")
  ls "$out/$t.jobs"/fuzz-*.log >/dev/null 2>&1 && logs=("$out/$t.jobs"/fuzz-*.log)
  if [ "$t" != dicom ] && grep -qE "ERROR: (libFuzzer|AddressSanitizer|UndefinedBehaviorSanitizer|LeakSanitizer)|runtime error:" "${logs[@]}"; then
    result="CRASH (see $out/crashes/$t)"; status=1
  fi
  if [ "$t" = dicom ]; then
    oom=0; fault=0; gone=0
    for f in "$out/crashes/$t"/*; do
      [ -f "$f" ] && [[ $f != *.replay ]] || continue
      # An input that fails no more alone (a timeout under load) is counted, not judged.
      if "$bin" -malloc_limit_mb=512 -rss_limit_mb=3072 -timeout=10 "$f" >"$f.replay" 2>&1; then
        gone=$((gone + 1))
      elif [ "$(innermost "$f.replay")" = gdcm ]; then
        if grep -q "ERROR: libFuzzer: out-of-memory" "$f.replay"; then oom=$((oom + 1)); else fault=$((fault + 1)); fi
      else
        result="CRASH outside GDCM (see $f.replay)"; status=1
      fi
    done
    [ $((oom + fault)) -gt 0 ] && [ "$result" = ok ] &&
      result="ok (inside GDCM, known: $oom allocate past the limit, $fault assert or fault)"
    [ "$gone" -gt 0 ] && [[ $result == ok* ]] && result="$result ($gone kept inputs did not fail again alone)"
  fi
  took=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  execs=$(cat "${logs[@]}" | grep -o 'stat::number_of_executed_units: [0-9]*' | awk '{s += $2} END {print s + 0}')
  [ "$execs" -gt 0 ] || execs=$(grep -oE '^#[0-9]+' "$out/$t.log" | tail -1 | tr -d '#')
  corpus=$(ls "$work/$t" | wc -l)
  rate=$(awk -v e="${execs:-0}" -v t="$took" 'BEGIN { printf "%d", (t > 0 ? e / t : 0) }')
  printf '%-14s %12s %8.1f %10s %8s %s\n' "$t" "${execs:-0}" "$took" "$rate" "$corpus" "$result"
  json+=$(printf '%s{"target": "fuzz_%s", "executions": %s, "seconds": %.1f, "execs_per_s": %s, "corpus": %s, "result": "%s"}' \
    "$([ "$json" = "[" ] || echo ", ")" "$t" "${execs:-0}" "$took" "$rate" "$corpus" "$result")
done
echo "$json]" >"$out/fuzz.json"
exit $status
