#!/usr/bin/python3
"""Keeps semmap-bench from rotting: runs every subcommand on tiny inputs and
checks that each prints one JSON object with the documented keys (see
tests/bench/*_bench.h), plus that bad arguments are refused with exit code 2.
Checks behaviour only, never speed.

Usage: bench_smoke.py SEMMAP_BENCH SAMPLE_DATASET_DIR
"""
import json
import os
import subprocess
import sys

TIMEOUT_S = 120
SUMMARY_KEYS = {"median", "p95", "p99", "mean", "max", "count"}
FRAME_STAGES = {"transform", "preprocessing", "segmentation", "assignment", "association", "likelihood", "frame"}


def run(bench, *args):
    done = subprocess.run([bench, *args], capture_output=True, text=True, timeout=TIMEOUT_S)
    return done.returncode, done.stdout, done.stderr


def run_json(bench, *args):
    code, out, err = run(bench, *args, "--json")
    if code != 0:
        raise AssertionError(f"semmap-bench {' '.join(args)} exited {code}:\n{err}")
    try:
        return json.loads(out)
    except json.JSONDecodeError as e:
        raise AssertionError(f"semmap-bench {' '.join(args)} --json did not print one JSON object: {e}\n{out}")


def require(obj, keys, where):
    missing = set(keys) - set(obj)
    if missing:
        raise AssertionError(f"{where}: missing keys {sorted(missing)} (has {sorted(obj)})")


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_frame(bench, sample):
    j = run_json(bench, "frame", "--data", sample, "--frames", "3", "--seeds", "2")
    require(j, {"benchmark", "frames", "ours_ms", "reference_ms", "ratio_median", "stages",
                "reference_components_ms", "components_ms", "maps", "command"}, "frame")
    assert j["frames"] == 3, f"frame: ran {j['frames']} frames, asked for 3"
    require(j["ours_ms"], SUMMARY_KEYS, "frame.ours_ms")
    require(j["reference_ms"], SUMMARY_KEYS, "frame.reference_ms")
    require(j["stages"], FRAME_STAGES, "frame.stages")
    for name, stage in j["stages"].items():
        require(stage, {"ours_ms", "reference_ms", "ratio_median"}, f"frame.stages.{name}")
    assert j["stages"]["frame"]["ours_ms"]["median"] > 0, "frame: the whole frame took no time"
    require(j["reference_components_ms"], {"voxel_grid", "planes", "outlier_removal", "visible_area_hull"},
            "frame.reference_components_ms")
    require(j["components_ms"], {"voxel_grid", "planes", "outlier_removal"}, "frame.components_ms")
    for side in ("ours", "reference"):
        require(j["maps"][side], {"objects", "eval"}, f"frame.maps.{side}")
        # The sample ships its ground truth, so both maps are scored.
        require(j["maps"][side]["eval"], {"gt", "tp", "fp", "polygon"}, f"frame.maps.{side}.eval")
    seeds = j["maps"]["ours_other_seeds"]
    assert [s["seed"] for s in seeds] == [1, 2], f"frame: other seeds {seeds}"
    for s in seeds:
        require(s["eval"], {"gt", "tp", "fp", "polygon"}, f"frame.maps.ours_other_seeds[{s['seed']}].eval")
    exact = j["maps"]["ours_exact_outliers"]
    require(exact, {"objects", "eval", "frame_ms", "outlier_removal_ms", "default_frame_ms",
                    "default_outlier_removal_ms"}, "frame.maps.ours_exact_outliers")
    require(exact["frame_ms"], SUMMARY_KEYS, "frame.maps.ours_exact_outliers.frame_ms")
    assert exact["frame_ms"]["count"] == 3, f"frame: the exact-statistic map ran {exact['frame_ms']['count']} frames"
    assert j["maps"]["ours"]["objects"] > 0, "frame: three frames of the sample should give objects"


def check_query(bench):
    j = run_json(bench, "query", "--objects", "1000", "--seconds", "0.5", "--clients", "2")
    require(j, {"benchmark", "maps", "clients", "seconds"}, "query")
    m = j["maps"]["1000"]
    require(m, {"build_s", "in_process_ms", "grpc", "semmapd_start_s"}, "query.maps.1000")
    for kind in ("near", "nearest", "region", "label"):
        require(m["in_process_ms"][kind], SUMMARY_KEYS | {"mean_results"}, f"query in_process_ms.{kind}")
        assert m["in_process_ms"][kind]["count"] > 0, f"query: no {kind} query ran"
    for kind in ("near", "nearest", "get_map"):
        g = m["grpc"][kind]
        require(g, {"qps", "errors", "latency_ms", "server_cpu_us_per_call", "client_cpu_us_per_call"},
                f"query grpc.{kind}")
        assert g["server_cpu_us_per_call"] > 0 and g["client_cpu_us_per_call"] > 0, \
            f"query: gRPC {kind} CPU time per call not measured: {g}"
        assert g["errors"] == 0, f"query: gRPC {kind} errors: {g.get('first_error')}"
        assert g["qps"] > 0, f"query: no gRPC {kind} query completed"


def check_reload(bench, sample):
    j = run_json(bench, "reload", "--objects", "1000", "--data", sample)
    require(j, {"benchmark", "objects", "with_clouds", "without_clouds"}, "reload")
    for variant in ("with_clouds", "without_clouds"):
        v = j[variant]
        require(v, {"points_per_object", "file_bytes", "file_bytes_per_object", "memory_bytes_per_object_estimate",
                    "rss_bytes_per_object", "objects_s", "reload_s", "semmapd_start_s", "semmapd_load_ms",
                    "semmapd_first_frame_s", "semmapd_first_cloud_s", "semmapd_clouds_s"}, f"reload.{variant}")
        assert is_number(v["reload_s"]) and v["file_bytes"] > 0, f"reload.{variant}: {v}"
        assert v["semmapd_first_cloud_s"] >= v["semmapd_first_frame_s"] >= v["semmapd_start_s"], \
            f"reload.{variant}: {v}"
    assert j["with_clouds"]["file_bytes"] > j["without_clouds"]["file_bytes"], "reload: clouds take no space"


def check_ingest(bench, sample):
    j = run_json(bench, "ingest", "--data", sample, "--frames", "4", "--streams", "1,2")
    require(j, {"benchmark", "frames_per_stream", "maps", "streams"}, "ingest")
    for n in ("1", "2"):
        run_ = j["streams"][n]
        require(run_, {"frames", "rejected", "seconds", "frames_per_s", "ack_latency_ms", "server_ms"},
                f"ingest.streams.{n}")
        assert run_["frames"] == 4 * int(n) and run_["rejected"] == 0, f"ingest.streams.{n}: {run_}"
        require(run_["ack_latency_ms"], SUMMARY_KEYS, f"ingest.streams.{n}.ack_latency_ms")


def check_subscriptions(bench, sample):
    j = run_json(bench, "subscriptions", "--data", sample, "--frames", "4", "--objects", "200",
                 "--subscriptions", "10")
    require(j, {"benchmark", "frames", "objects", "subscriptions", "frame_ms", "with_subscriptions_ms",
                "subscriptions_ms", "ratio_median", "transitions", "command"}, "subscriptions")
    assert j["frames"] == 4 and j["objects"] == 200 and j["subscriptions"] == 10, f"subscriptions: {j}"
    for key in ("frame_ms", "with_subscriptions_ms", "subscriptions_ms"):
        require(j[key], SUMMARY_KEYS, f"subscriptions.{key}")
    assert j["with_subscriptions_ms"]["median"] >= j["frame_ms"]["median"], "subscriptions: the sum is smaller"


def fresh_schema(name):
    """A new schema of the test PostgreSQL database and its URL; None without SEMMAP_TEST_POSTGRES."""
    base = os.environ.get("SEMMAP_TEST_POSTGRES")
    if not base:
        return None
    subprocess.run(["psql", base, "-qc", f"DROP SCHEMA IF EXISTS {name} CASCADE; CREATE SCHEMA {name}"],
                   check=True, capture_output=True, timeout=TIMEOUT_S)
    return base + ("&" if "?" in base else "?") + "options=-csearch_path%3D" + name


def check_postgres(bench, sample):
    url = fresh_schema("bench_smoke_ingest")
    if url is None:
        print("bench_smoke: SEMMAP_TEST_POSTGRES is not set: ingest --db and fleet not run (tests/run sets it)")
        return
    j = run_json(bench, "ingest", "--data", sample, "--frames", "3", "--streams", "1", "--db", url)
    assert j["database"] == "postgresql" and j["streams"]["1"]["rejected"] == 0, f"ingest --db: {j}"
    j = run_json(bench, "fleet", "--data", sample, "--frames", "6", "--kills", "1", "--db", fresh_schema("bench_smoke_fleet"))
    require(j, {"benchmark", "frames", "window", "poll_s", "staleness_ms", "kills", "takeover_ms",
                "durable_frames_lost"}, "fleet")
    require(j["staleness_ms"], SUMMARY_KEYS, "fleet.staleness_ms")
    require(j["takeover_ms"], SUMMARY_KEYS, "fleet.takeover_ms")
    assert j["kills"] == 1 and j["takeover_ms"]["count"] == 1 and j["durable_frames_lost"] == 0, f"fleet: {j}"


def check_usage_errors(bench):
    for args in (["nonsense"], ["frame", "--frames", "abc"], ["query", "--objects", "0"], ["reload", "--bogus"]):
        code, _, err = run(bench, *args)
        assert code == 2, f"semmap-bench {' '.join(args)}: exit {code}, expected 2 (usage error)"
        assert "semmap-bench" in err, f"semmap-bench {' '.join(args)}: no message on stderr"
    code, out, _ = run(bench, "--help")
    assert code == 0 and "frame" in out and "--json" in out, "semmap-bench --help"


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    bench, sample = sys.argv[1], sys.argv[2]
    check_usage_errors(bench)
    check_frame(bench, sample)
    check_query(bench)
    check_reload(bench, sample)
    check_ingest(bench, sample)
    check_subscriptions(bench, sample)
    check_postgres(bench, sample)
    print("bench_smoke: every subcommand ran and reported its keys")


if __name__ == "__main__":
    main()
