#!/usr/bin/python3
"""Renders docs/PERFORMANCE.md from the JSON that update_performance_md.sh
collected (RESULTS_DIR/{frame,frame_retained,ingest,ingest_shared,ingest_postgres,ingest_postgres_shared,fleet,query,
reload,subscriptions}.json, their .run.json with
command and duration, machine.json). Prints the Markdown on stdout.

Every figure comes from those files; the only numbers written here are the
issue's goals, which the results are compared against.

Usage: performance_md.py RESULTS_DIR
"""
import json
import os
import sys

# What issue 7 and the README report for the paper's own code, quoted (not
# measured here) so that the reconstruction's figures can be read against them.
PAPER_CODE_TIMES = ("issue 7 reports ~265 ms median per redkitchen frame for the paper's own code on this kind of "
                    "machine (statistical outlier removal ~95 ms, visible-area hull ~34 ms, Euclidean clustering "
                    "~40 ms, voxel grid ~21 ms, table RANSAC ~18 ms, association ~21 ms)")
PAPER_CODE_MAP = "the README's Results give TP 7/16, FP 10 for the paper's own code on the 500 redkitchen frames"

# Issue 7's goals.
GOAL_FRAME_MEDIAN_MS = 10.0
GOAL_FRAME_SPEEDUP = 10.0
GOAL_INGEST_4_STREAMS_FPS = 60.0
GOAL_QUERY_P99_MS = 0.2
GOAL_QUERY_OBJECTS = "100000"
GOAL_GRPC_QPS = 20000.0
GOAL_RELOAD_OBJECTS = 100000
GOAL_RELOAD_S = 2.0
GOAL_SUBSCRIPTIONS = 100            # issue 29: standing queries on a
GOAL_SUBSCRIPTION_OBJECTS = 1000    # map this large may grow the frame
GOAL_SUBSCRIPTION_GROWTH = 1.05     # median by at most this factor

STAGE_TITLES = [
    ("transform", "transform (depth to map-frame points)"),
    ("preprocessing", "preprocessing (voxel grid, planes, outliers)"),
    ("segmentation", "segmentation (Euclidean clustering)"),
    ("assignment", "assignment (boxes to clusters)"),
    ("association", "association + update"),
    ("likelihood", "likelihood"),
    ("frame", "**whole frame**"),
]
COMPONENT_TITLES = [
    ("voxel_grid", "pcl::VoxelGrid"),
    ("planes", "RANSAC planes (SACSegmentation + ExtractIndices)"),
    ("outlier_removal", "pcl::StatisticalOutlierRemoval"),
    ("visible_area_hull", "visible-area pcl::ConvexHull"),
]


def load(directory, name):
    path = os.path.join(directory, name + ".json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


# The mapping metrics of the engine before the issue 7 optimisations, from
# the same benchmark (the first generated docs/PERFORMANCE.md): what "no
# worse" is measured against. "matches": its polygon IoU, Hausdorff m and
# CoM m per matched ground-truth object (its map replayed again at 7828b5e
# and scored with `semmapctl eval --json`, which gives the summary above):
# shape means over two maps' matches compare different objects when the
# maps match different ones, so shapes are compared over the objects both
# match.
BASELINE_MAP = {"source": "7828b5e", "frames": 500, "tp": 9, "fp": 14, "iou": 0.696, "hausdorff_m": 0.089,
                "com_m": 0.025,
                "matches": {"table_1": (0.887, 0.157, 0.048), "chair_1": (0.748, 0.115, 0.024),
                            "chair_2": (0.660, 0.044, 0.008), "chair_3": (0.588, 0.063, 0.040),
                            "chair_4": (0.682, 0.163, 0.040), "mug_1": (0.736, 0.057, 0.016),
                            "mug_2": (0.554, 0.042, 0.012), "box_1": (0.780, 0.092, 0.023),
                            "remote_1": (0.628, 0.071, 0.018)}}
SHAPE_METRICS = ("iou", "hausdorff_m", "com_m")


METRIC_NAMES = {"tp": "TP", "fp": "FP", "iou": "IoU", "hausdorff_m": "Hausdorff", "com_m": "CoM"}
HIGHER_IS_BETTER = {"tp": True, "fp": False, "iou": True, "hausdorff_m": False, "com_m": False}


def map_metrics(ev):
    """The compared metrics of one map's eval, at the baseline's printed precision."""
    p = ev.get("polygon") or {}
    return {"tp": ev["tp"], "fp": ev["fp"], "iou": round(p.get("iou", {}).get("mean", 0.0), 3),
            "hausdorff_m": round(p.get("hausdorff_m", {}).get("mean", 0.0), 3),
            "com_m": round(p.get("com_m", {}).get("mean", 0.0), 3)}


def common_shapes(ev):
    """Shape means over the ground-truth objects both this map and the
    baseline match: (objects, {metric: (this map, baseline)}), or None when
    the eval has no per-object scores."""
    matches = {m["gt"]: m["polygon"] for m in ev.get("matches") or [] if m.get("tp", True)}
    common = sorted(set(matches) & set(BASELINE_MAP["matches"]))
    if not matches or not common:
        return None
    out = {}
    for i, k in enumerate(SHAPE_METRICS):
        now = round(sum(matches[g][k] for g in common) / len(common), 3)
        before = round(sum(BASELINE_MAP["matches"][g][i] for g in common) / len(common), 3)
        out[k] = (now, before)
    return common, out


def is_worse(metric, value, baseline):
    return value < baseline if HIGHER_IS_BETTER[metric] else value > baseline


def map_status(ev, seed_evals):
    """Which metrics are worse than the baseline's (TP and FP as counts,
    shapes over the objects both maps match), and for those how they vary
    with the plane-sample seed alone (the other seeds' range)."""
    now = map_metrics(ev)
    worse = [k for k in ("tp", "fp") if is_worse(k, now[k], BASELINE_MAP[k])]
    common = common_shapes(ev)
    if common is None:  # no per-object scores: the means over all matches
        worse += [k for k in SHAPE_METRICS if is_worse(k, now[k], BASELINE_MAP[k])]
    else:
        worse += [k for k, (a, b) in common[1].items() if is_worse(k, a, b)]
    text = "**met**" if not worse else "not met: " + ", ".join(METRIC_NAMES[k] for k in worse) + " worse"
    if common is not None:
        objects, shapes = common
        matched = {m["gt"] for m in ev.get("matches") or []}
        only_here = sorted(matched - set(BASELINE_MAP["matches"]))
        only_before = sorted(set(BASELINE_MAP["matches"]) - matched)
        text += (f" (shapes over the {len(objects)} objects both maps match, this map vs "
                 f"{BASELINE_MAP['source']}: " +
                 ", ".join(f"{METRIC_NAMES[k]} {a:g} vs {b:g}" for k, (a, b) in shapes.items()) +
                 (f"; matched only here: {', '.join(only_here)}" if only_here else "") +
                 (f"; only by {BASELINE_MAP['source']}: {', '.join(only_before)}" if only_before else "") + ")")
    if worse and seed_evals:
        # Each metric as it was judged: counts, or shapes over the objects
        # each seed's map and the baseline both match.
        def judged(e):
            m = map_metrics(e)
            c = common_shapes(e) if common is not None else None
            if c is not None:
                m.update({k: a for k, (a, b) in c[1].items()})
            return m
        others = [judged(e) for e in seed_evals]
        text += " (with the other plane-sample seeds: " + "; ".join(
            f"{METRIC_NAMES[k]} {min(o[k] for o in others):g} to {max(o[k] for o in others):g}" for k in worse) + ")"
    return text


def f(value, decimals=2):
    return "-" if value is None else f"{value:.{decimals}f}"


def status(met):
    return "not measured" if met is None else ("**met**" if met else "not met")


def get(obj, *keys):
    for k in keys:
        if not isinstance(obj, dict) or k not in obj:
            return None
        obj = obj[k]
    return obj


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def eval_cells(ev):
    if not ev:
        return ["-"] * 5
    p = ev["polygon"]
    counts = [f"{ev['tp']}/{ev['gt']}", str(ev["fp"])]
    if not ev.get("pairs", ev["tp"]):  # shape scores are over the matched pairs: none
        return counts + ["-"] * 3
    return counts + [f"{p['iou']['mean']:.3f} +- {p['iou']['std']:.3f}", f"{p['hausdorff_m']['mean']:.3f}",
                     f"{p['com_m']['mean']:.3f}"]


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    d = sys.argv[1]
    machine = load(d, "machine")
    names = ("frame", "frame_retained", "ingest", "ingest_shared", "query", "reload", "subscriptions",
             "ingest_postgres", "ingest_postgres_shared", "fleet")
    (frame, frame_retained, ingest, ingest_shared, query, reload_, subscriptions, ingest_postgres,
     ingest_postgres_shared, fleet) = (load(d, n) for n in names)
    runs = {n: load(d, n + ".run") for n in names}
    md = []
    w = md.append

    w("# Performance")
    w("")
    w(f"Generated by `{machine['script']}` on {machine['started']}. **Do not edit by hand**: rerun the script "
      "(it runs the commands below and rewrites this file). Every figure is measured in that run; the benchmarks "
      "live in `tests/bench/` (`semmap-bench --help`) and never fail on speed.")
    w("")
    if machine.get("quick"):
        w("**Quick run** (`--quick`: a few frames, small maps) to check the script: these figures are not the "
          "benchmark's.")
        w("")
    w("## Machine")
    w("")
    w(table(["", ""], [
        ["CPU", machine["cpu"]],
        ["cores (nproc)", machine["cores"]],
        ["memory", machine["memory"]],
        ["kernel / OS", f"{machine['kernel']} / {machine['os']}"],
        ["build", f"{machine['build_type'] or 'unknown'}, commit {machine['commit']}"],
        ["load average (1, 5, 15 min) before / after", f"{machine['load_before']} / {machine['load_after']}"],
    ]))
    w("")
    load_1min = max(float(machine["load_before"].split()[0]), float(machine["load_after"].split()[0]))
    if load_1min > machine["cores"] * 0.75:
        w(f"The machine was shared during the run (load average up to {load_1min:.1f} on {machine['cores']} cores): "
          "other processes took CPU time, so medians and especially p95/p99 are higher than on an idle machine. "
          "Rerun the script on a quiet machine for figures to compare against.")
        w("")
    w("## Commands")
    w("")
    w("```sh")
    w(machine["script"])
    for name in names:
        if runs[name]:
            w(f"{runs[name]['command']}   # {runs[name]['seconds']} s")
    w("```")
    w("")

    # ---- goals ----
    w("## Goals of issue 7, where they stand")
    w("")
    rows = []
    ours_median = get(frame, "ours_ms", "median")
    ratio = get(frame, "ratio_median")
    frames = get(frame, "frames")
    # With freed memory retained both pipelines page-fault less, the
    # reference (which allocates more per frame) much less: the ratio
    # depends on the heap, so both runs are shown; the goal is judged on the
    # default heap's.
    retained_median = get(frame_retained, "ours_ms", "median")
    retained_ratio = get(frame_retained, "ratio_median")
    retained_note = (lambda value, unit: f" (memory retained: {f(value)}{unit})" if value is not None else "")
    rows.append(["whole frame median on one core", f"<= {GOAL_FRAME_MEDIAN_MS:g} ms",
                 f"{f(ours_median)} ms{retained_note(retained_median, ' ms')}",
                 status(None if ours_median is None else ours_median <= GOAL_FRAME_MEDIAN_MS)])
    rows.append(["faster than the reference, same run (reference / ours, median)", f">= {GOAL_FRAME_SPEEDUP:g}x",
                 f"{f(ratio)}x{retained_note(retained_ratio, 'x')}",
                 status(None if ratio is None else ratio >= GOAL_FRAME_SPEEDUP)])
    ours_eval = get(frame, "maps", "ours", "eval")
    seed_evals = [s["eval"] for s in (get(frame, "maps", "ours_other_seeds") or []) if s.get("eval")]
    if ours_eval:
        cells = eval_cells(ours_eval)
        rows.append(["mapping metrics on redkitchen no worse",
                     f"no worse than before the optimisation ({BASELINE_MAP['source']}: TP {BASELINE_MAP['tp']}, "
                     f"FP {BASELINE_MAP['fp']}, IoU {BASELINE_MAP['iou']}, Hausdorff {BASELINE_MAP['hausdorff_m']} m, "
                     f"CoM {BASELINE_MAP['com_m']} m; shapes compared over the objects both maps match)",
                     f"TP {cells[0]}, FP {cells[1]}, IoU {cells[2]}, Hausdorff {cells[3]} m, CoM {cells[4]} m "
                     f"({frames} frames)",
                     map_status(ours_eval, seed_evals) if frames == BASELINE_MAP["frames"] else
                     f"not compared: the baseline is over {BASELINE_MAP['frames']} frames"])
    fps4 = get(ingest, "streams", "4", "frames_per_s")
    rows.append([f"ingest over gRPC, 4 streams, {machine['cores']} cores", f">= {GOAL_INGEST_4_STREAMS_FPS:g} frames/s",
                 f"{f(fps4, 1)} frames/s", status(None if fps4 is None else fps4 >= GOAL_INGEST_4_STREAMS_FPS)])
    near99 = get(query, "maps", GOAL_QUERY_OBJECTS, "in_process_ms", "near", "p99")
    nearest99 = get(query, "maps", GOAL_QUERY_OBJECTS, "in_process_ms", "nearest", "p99")
    both = None if near99 is None or nearest99 is None else max(near99, nearest99) <= GOAL_QUERY_P99_MS
    rows.append([f"near / nearest p99 in process, {int(GOAL_QUERY_OBJECTS):,} objects", f"<= {GOAL_QUERY_P99_MS:g} ms",
                 f"{f(near99, 3)} / {f(nearest99, 3)} ms", status(both)])
    qps_near = get(query, "maps", GOAL_QUERY_OBJECTS, "grpc", "near", "qps")
    qps_nearest = get(query, "maps", GOAL_QUERY_OBJECTS, "grpc", "nearest", "qps")
    both = None if qps_near is None or qps_nearest is None else min(qps_near, qps_nearest) >= GOAL_GRPC_QPS
    clients, in_flight = get(query, "clients"), get(query, "in_flight") or 1
    calls = f"{clients * in_flight} calls in flight" if clients else "clients unknown"
    # What a call cost the server and the clients sharing its cores, and the
    # setup's ceiling (GetMap), when the results have them.
    def cpu_of(kind):
        us = [get(query, "maps", GOAL_QUERY_OBJECTS, "grpc", kind, side)
              for side in ("server_cpu_us_per_call", "client_cpu_us_per_call")]
        return us if all(c is not None and c >= 0 for c in us) else None
    near_cpu, nearest_cpu, floor_cpu = cpu_of("near"), cpu_of("nearest"), cpu_of("get_map")
    qps_floor = get(query, "maps", GOAL_QUERY_OBJECTS, "grpc", "get_map", "qps")
    cpu_note = ""
    if near_cpu and nearest_cpu:
        cpu_note = (f"CPU a call, semmapd / clients: near {near_cpu[0]:.0f} / {near_cpu[1]:.0f} us, "
                    f"nearest {nearest_cpu[0]:.0f} / {nearest_cpu[1]:.0f} us")
        if floor_cpu and qps_floor is not None:
            cpu_note += (f"; GetMap, a call that does next to nothing, {qps_floor:.0f} qps at "
                         f"{floor_cpu[0]:.0f} / {floor_cpu[1]:.0f} us")
        cpu_note = f" ({cpu_note})"
    rows.append([f"queries/s over gRPC, {machine['cores']} cores ({calls}, "
                 f"{int(GOAL_QUERY_OBJECTS):,} objects)", f">= {GOAL_GRPC_QPS:,.0f}",
                 f"near {f(qps_near, 0)} / nearest {f(qps_nearest, 0)}{cpu_note}", status(both)])
    reload_s = get(reload_, "with_clouds", "reload_s")
    start_s = get(reload_, "with_clouds", "semmapd_start_s")
    clouds_s = get(reload_, "with_clouds", "semmapd_clouds_s")
    first_frame_s = get(reload_, "with_clouds", "semmapd_first_frame_s")
    first_cloud_s = get(reload_, "with_clouds", "semmapd_first_cloud_s")
    measured_objects = get(reload_, "objects")
    # The goal is the server's restart: semmapd's start with the file until
    # it answers every query (a cloud not read yet comes from the database)
    # and applies frames (a frame reads the clouds it reaches first). When
    # its writer has every cloud in memory is reported beside it.
    restart_s = first_cloud_s if first_cloud_s is not None else get(reload_, "with_clouds", "objects_s")
    met = None if restart_s is None or measured_objects != GOAL_RELOAD_OBJECTS else restart_s <= GOAL_RELOAD_S
    rows.append([f"reload of {GOAL_RELOAD_OBJECTS:,} objects (with clouds)", f"<= {GOAL_RELOAD_S:g} s",
                 f"semmapd answers queries {f(start_s)} s after exec, has applied a frame {f(first_frame_s)} s and "
                 f"served the point cloud it reads last {f(first_cloud_s)} s after exec; every cloud in memory after "
                 f"{f(clouds_s)} s; in process, whole map with clouds (MapStore::open + loadAll, 4 KiB pages) "
                 f"{f(reload_s)} s ({measured_objects} objects)",
                 status(met)])
    w(table(["goal", "target", "this run", "status"], rows))
    w("")
    if subscriptions:
        growth = get(subscriptions, "ratio_median")
        measured = (get(subscriptions, "subscriptions"), get(subscriptions, "objects"))
        met = None if growth is None or measured != (GOAL_SUBSCRIPTIONS, GOAL_SUBSCRIPTION_OBJECTS) else \
            growth <= GOAL_SUBSCRIPTION_GROWTH
        w("Issue 29 (standing queries):")
        w("")
        w(table(["goal", "target", "this run", "status"], [[
            f"frame median with {GOAL_SUBSCRIPTIONS} subscriptions on a {GOAL_SUBSCRIPTION_OBJECTS:,}-object map",
            f"<= {GOAL_SUBSCRIPTION_GROWTH:g}x without",
            f"{f(growth, 3)}x ({f(get(subscriptions, 'frame_ms', 'median'))} -> "
            f"{f(get(subscriptions, 'with_subscriptions_ms', 'median'))} ms; {measured[0]} subscriptions, "
            f"{measured[1]} objects)", status(met)]]))
        w("")

    # ---- frame ----
    if frame:
        w("## Frame pipeline")
        w("")
        pinned = f"pinned to CPU {frame['pinned_cpu']}" if frame["pinned_cpu"] >= 0 else "not pinned"
        w(f"`{frame['frames']}` frames of `{frame['dataset']}` ({frame['rejected']} rejected), with their detections. "
          f"Both pipelines run in one process, on one thread ({pinned}), on the same frames one after the other; "
          "frame loading is not timed. *Ours* is `semmap::Mapper` with its default configuration, stage times from "
          "its `FrameResult`. *Reference* is the paper's pipeline rebuilt from PCL's stock components with the "
          "paper's parameters (`tests/bench/reference_pipeline.h` says which and where they come from).")
        w("")
        rows = []
        for key, title in STAGE_TITLES:
            s = frame["stages"][key]
            rows.append([title, f(s["ours_ms"]["median"]), f(s["ours_ms"]["p95"]), f(s["reference_ms"]["median"]),
                         f(s["reference_ms"]["p95"]), f(s["ratio_median"]) + "x"])
        w(table(["stage", "ours median ms", "ours p95 ms", "reference median ms", "reference p95 ms",
                 "reference / ours (median)"], rows))
        w("")
        w("Where the reference's preprocessing and likelihood time goes (its PCL components), beside ours' same "
          "steps (ours has no visible-area hull: it tests each object's visibility against the depth image):")
        w("")
        rows = []
        for key, title in COMPONENT_TITLES:
            ref_c = frame["reference_components_ms"][key]
            ours_c = frame.get("components_ms", {}).get(key)
            cells = [title, f(ref_c["median"]), f(ref_c["p95"])]
            if ours_c:
                ratio = ref_c["median"] / ours_c["median"] if ours_c["median"] > 0 else 0.0
                cells += [f(ours_c["median"]), f(ours_c["p95"]), f(ratio) + "x"]
            else:
                cells += ["-", "-", "-"]
            rows.append(cells)
        w(table(["reference component", "median ms", "p95 ms", "ours median ms", "ours p95 ms",
                 "reference / ours (median)"], rows))
        w("")
        w("Map quality as issue 26 scores it (all matched pairs, clean and heavy-noise detectors, with the "
          "commands): [MAP_QUALITY.md](MAP_QUALITY.md).\n")
        w("The maps both pipelines built in this run, scored like `semmapctl eval` (all objects, no likelihood "
          "threshold); then ours again (untimed) with other seeds of the random subset its plane fit scores "
          "hypotheses on (`mapper.preprocess.planes.random_seed`, default 12345): how far the metrics move with "
          "that alone, the yardstick for any change of them.")
        w("")
        rows = []
        for side in ("ours", "reference"):
            m = frame["maps"][side]
            rows.append([side, m["objects"]] + eval_cells(m["eval"]))
        for s in get(frame, "maps", "ours_other_seeds") or []:
            rows.append([f"ours, plane-sample seed {s['seed']}", s["objects"]] + eval_cells(s["eval"]))
        exact = get(frame, "maps", "ours_exact_outliers")
        if exact and exact.get("eval"):
            rows.append(["ours with outlier removal on, exact statistic (`outliers.enabled = true`, `statistic_cell_m = 0`)", exact["objects"]] +
                        eval_cells(exact["eval"]))
        w(table(["map", "objects", "TP", "FP", "polygon IoU", "Hausdorff m", "CoM m"], rows))
        w("")
        if exact:
            w("The last row is ours at the default seed with the paper's statistical outlier removal on, every "
              "point its own statistic (PCL's rule; `mapper.preprocess.outliers.enabled = true`, `statistic_cell_m = 0`; "
              "the default leaves the stage out, docs/MAP_QUALITY.md says why), mapped "
              "after the timed run with a default mapper taking every frame in turn (the order swapped every other "
              f"frame): frame median {f(exact['frame_ms']['median'])} ms against the default's "
              f"{f(get(exact, 'default_frame_ms', 'median'))} ms, outlier removal "
              f"{f(exact['outlier_removal_ms']['median'])} ms against "
              f"{f(get(exact, 'default_outlier_removal_ms', 'median'))} ms." +
              (" The default's median here is below the timed run's: there each of ours' frames follows a reference "
               "frame, here one of ours'." if (get(exact, "default_frame_ms", "median") or 1e9) <
               (get(frame, "ours_ms", "median") or 0) else ""))
            w("")
        if frame_retained:
            w("The same frames again with `--retain-freed-memory` (freed memory stays in the process, so buffers "
              "allocated anew every frame do not page-fault again): the difference is what the allocator and the "
              "kernel's page faults cost per frame on this machine, not the pipelines' own work.")
            w("")
            rows = []
            for key, title in STAGE_TITLES:
                a, b = frame["stages"][key], frame_retained["stages"][key]
                rows.append([title, f(a["ours_ms"]["median"]), f(b["ours_ms"]["median"]),
                             f(a["reference_ms"]["median"]), f(b["reference_ms"]["median"])])
            w(table(["stage", "ours median ms", "ours, memory retained", "reference median ms",
                     "reference, memory retained"], rows))
            w("")
        w("The stage boundaries differ slightly: ours computes an observation's shapes inside association, the "
          "reference inside assignment; the reference's likelihood includes its visible-area hull. The whole-frame "
          "figures compare exactly the same work per frame: one frame in, the map updated.")
        w("")

    # ---- ingest ----
    if ingest:
        w("## Ingest over gRPC")
        w("")
        w(f"A `semmapd` child process on loopback with a fresh database; each stream replays the first "
          f"{ingest['frames_per_stream']} frames of `{ingest['dataset']}` with their depth PNGs as they are, at most "
          f"{ingest['window']} frames ahead of the replies (as `semmapctl replay`). frames/s = frames answered / "
          "(last reply - first send); the ack latency is send to reply per frame and includes the wait behind the "
          "frames sent ahead and the database commit. First each stream into a map of its own, then all streams "
          "into one map (several robots sharing it: one writer applies the frames in order, and prepares a "
          "batch of waiting frames on the cores other maps leave idle, `server.frame_threads`).")
        w("")
        rows = []
        for run_, maps, database in ((ingest, "one per stream", "SQLite"), (ingest_shared, "one for all", "SQLite"),
                                     (ingest_postgres, "one per stream", "PostgreSQL"),
                                     (ingest_postgres_shared, "one for all", "PostgreSQL")):
            if not run_:
                continue
            for n, r in sorted(run_["streams"].items(), key=lambda kv: int(kv[0])):
                s = r["server_ms"]
                rows.append([database, maps, n, r["frames"], r["rejected"], f(r["seconds"]), f(r["frames_per_s"]),
                             f(r["ack_latency_ms"]["median"], 1), f(r["ack_latency_ms"]["p99"], 1),
                             f(s["decode"]["median"], 1), f(s["pipeline"]["median"], 1), f(s["queue"]["median"], 1),
                             f(s["commit"]["median"], 1)])
        w(table(["database", "maps", "streams", "frames", "rejected", "seconds", "frames/s", "ack p50 ms",
                 "ack p99 ms", "server decode ms", "server pipeline ms", "server queue ms", "server commit ms"], rows))
        w("")
        w("(server columns: medians of the per-stage timings semmapd returns with each reply; PostgreSQL: a "
          "throwaway cluster on this machine, `tests/support/pg_cluster.sh`, over its Unix socket, `fsync` on)")
        w("")

    # ---- fleet ----
    if fleet:
        w("## Two semmapd on one PostgreSQL database")
        w("")
        w(f"`server.fleet_address` set on both, `server.fleet_poll_s` {fleet['poll_s']:g} (the default), the "
          f"cluster above. Follower staleness: {fleet['frames']} frames to the writer (window {fleet['window']}); "
          "a client polls the follower's GetMap back to back; staleness of a version = when the follower first "
          "answered with it minus when the writer's durable ack for it arrived. Takeover: the writer SIGKILLed "
          f"{fleet['kills']} times, each time from the kill to the first frame the other instance applies durably "
          "(probed every 20 ms); the killed one is restarted as the next follower.")
        w("")
        st, tk = fleet["staleness_ms"], fleet["takeover_ms"]
        w(table(["measure", "samples", "median ms", "p95 ms", "max ms"],
                [["follower staleness", st["count"], f(st["median"], 1), f(st["p95"], 1), f(st["max"], 1)],
                 ["takeover after SIGKILL", tk["count"], f(tk["median"], 0), f(tk["p95"], 0), f(tk["max"], 0)]]))
        w("")
        w(f"Durable frames lost over the kills: {fleet['durable_frames_lost']}.")
        w("")

    # ---- queries ----
    if query:
        w("## Queries")
        w("")
        w("Synthetic maps with the class mix, footprint sizes and point counts of the replayed redkitchen map, "
          "2 objects per square metre (`tests/bench/synthetic_map.h`). In process: core's query functions on one "
          f"thread, {query['seconds']} s per kind. near = objects of a class within 1 m of one given object; "
          "nearest = the 3 nearest objects of a class to a point; region = objects in a 2 m circle; label = every "
          "object of a class.")
        w("")
        rows = []
        for n, m in sorted(query["maps"].items(), key=lambda kv: int(kv[0])):
            row = [f"{int(n):,}"]
            for kind in ("near", "nearest", "region", "label"):
                k = m["in_process_ms"][kind]
                row.append(f"{k['median']:.4f} / {k['p99']:.4f} ({k['mean_results']:.0f})")
            rows.append(row)
        w(table(["objects", "near p50 / p99 ms (results)", "nearest", "region", "label"], rows))
        w("")
        if any("grpc" in m for m in query["maps"].values()):
            w(f"Over gRPC: the map stored with `MapStore` (without clouds) and served by a `semmapd` child process; "
              f"{query['clients']} client threads, each with its own connection and completion queue, keep "
              f"{query.get('in_flight', 1)} asynchronous calls in flight each (a reply starts the next call) "
              f"for {query['seconds']} s per kind; the clients run on the same {machine['cores']} cores as the "
              "server. *CPU us a call*: the CPU time (user + system) semmapd and the client threads used over the "
              "calls' window, divided by the calls answered: their sum times the queries per second is the cores "
              "kept busy, and how they split it is what each side costs. *GetMap* is the same load on a method "
              "that does next to nothing (the map's counters): what gRPC, loopback TCP and the clients cost "
              "without a query, the ceiling of this setup.")
            w("")
            rows = []
            for n, m in sorted(query["maps"].items(), key=lambda kv: int(kv[0])):
                if "grpc" not in m:
                    continue
                row = [f"{int(n):,}"]
                for kind in ("near", "nearest", "get_map"):
                    g = m["grpc"].get(kind)
                    if g is None:  # results of a bench without it
                        row += ["-"] * 4
                        continue
                    server_us, client_us = g.get("server_cpu_us_per_call", -1), g.get("client_cpu_us_per_call", -1)
                    row += [f(g["qps"], 0), f"{g['latency_ms']['median']:.3f} / {g['latency_ms']['p99']:.3f}",
                            "-" if server_us < 0 or client_us < 0 else f"{server_us:.0f} / {client_us:.0f}",
                            str(g["errors"])]
                row.append(f(m.get("semmapd_start_s")))
                rows.append(row)
            w(table(["objects", "near qps", "near p50 / p99 ms", "near CPU us a call, semmapd / clients", "errors",
                     "nearest qps", "nearest p50 / p99 ms", "nearest CPU us a call, semmapd / clients", "errors",
                     "GetMap qps", "GetMap p50 / p99 ms", "GetMap CPU us a call, semmapd / clients", "errors",
                     "semmapd start s"], rows))
            w("")

    # ---- reload ----
    if reload_:
        w("## Memory and reload")
        w("")
        w(f"A synthetic map of {reload_['objects']:,} objects written with `MapStore` into its own SQLite file, with "
          "clouds (each object its class's point count, per-voxel evidence counts) and without. Bytes per object: "
          "file size / objects; the in-memory size estimated from the containers (allocations as glibc sizes "
          "them, R-tree entries at R*-tree fill); the resident-set growth of loading it. In process, with glibc's "
          "default heap: *objects s* = `MapStore::open` + `loadAll` without clouds (objects decoded, R-tree "
          "bulk-loaded: what semmapd reads before it serves), *reload s* = the same with clouds, the whole map. "
          "`semmapd` started with the file: *start s* from exec until it listens and answers queries, *load ms* "
          "as semmapd logs it, *first frame s* from exec until it has applied a frame sent as soon as it listens "
          "(the frame reads the clouds of the objects it can reach first), *last cloud query s* until it has "
          "answered a query for the point cloud of the object it reads last, asked right after that frame (a "
          "cloud not read yet comes from the database), *clouds s* from exec until it logs that every point "
          "cloud is in memory (its writer reads them after the start, in batches between frames). "
          "semmapd puts its heap on transparent huge pages (server/main.cpp): with 4 KiB pages most of a large "
          "reload is page faults. Huge pages need free 2 MiB blocks of memory: where other work has just "
          "fragmented it (here: the in-process loads just before), the kernel compacts memory first or falls "
          "back to small pages, and a start takes longer than one right after another start (see "
          "docs/OPERATIONS.md, Capacity).")
        w("")
        rows = []
        for variant, title in (("with_clouds", "with clouds"), ("without_clouds", "without clouds")):
            v = reload_[variant]
            rows.append([title, f(v["points_per_object"], 0), f(v["file_bytes_per_object"], 0),
                         f(v["memory_bytes_per_object_estimate"], 0), f(v["rss_bytes_per_object"], 0), f(v["write_s"]),
                         f(v.get("objects_s"), 3), f(v["reload_s"], 3), f(v["semmapd_start_s"]),
                         f(v["semmapd_load_ms"], 0), f(v.get("semmapd_first_frame_s")),
                         f(v.get("semmapd_first_cloud_s")), f(v.get("semmapd_clouds_s"))])
        w(table(["map", "points / object", "file B / object", "memory B / object (estimate)", "RSS B / object",
                 "write s", "objects s", "reload s", "semmapd start s", "semmapd load ms", "semmapd first frame s",
                 "semmapd last cloud query s", "semmapd clouds s"], rows))
        w("")

    # ---- subscriptions ----
    if subscriptions:
        w("## Standing queries")
        w("")
        w(f"`{subscriptions['frames']}` frames of `{subscriptions['dataset']}` applied by one `Mapper` that starts "
          f"from a synthetic map of {subscriptions['objects']:,} objects laid around the first camera (so frames "
          "change some of them as well as their own); after each frame, as a map's writer does, "
          f"{subscriptions['subscriptions']} standing queries (region, *on* and *near* queries in turn over the "
          "synthetic classes) take the frame's change set and share one `PairGeometry` (the footprint distance "
          "or overlap of a pair several queries ask about is computed once). One thread; *frame* is the apply "
          "alone, *with subscriptions* the apply and the queries of the same frame, so the ratio of the medians "
          "is the growth of the frame pipeline's median. A map without subscriptions skips the step.")
        w("")
        rows = [[name, f(get(subscriptions, key, "median"), 3), f(get(subscriptions, key, "p95"), 3),
                 f(get(subscriptions, key, "p99"), 3)]
                for name, key in (("frame", "frame_ms"), ("frame + subscriptions", "with_subscriptions_ms"),
                                  ("subscriptions alone", "subscriptions_ms"))]
        w(table(["", "median ms", "p95 ms", "p99 ms"], rows))
        w("")
        w(f"Median growth: {f(get(subscriptions, 'ratio_median'), 3)}x; the queries produced "
          f"{subscriptions['transitions']} ENTER / EXIT events.")
        w("")

    w("## What the reference reproduces, and what it leaves out")
    w("")
    w("It reproduces the paper's pipeline as the README describes it, with PCL's stock components: depth to "
      "cloud and `pcl::transformPointCloud`, `pcl::VoxelGrid` (2 cm), `pcl::SACSegmentation` RANSAC planes "
      "(horizontal planes below 0.15 m are the floor and removed, larger ones above kept as table points, vertical "
      "planes removed as walls, each with `pcl::ExtractIndices`), `pcl::StatisticalOutlierRemoval` (k = 50, "
      "1 sigma), `pcl::EuclideanClusterExtraction` with a kd-tree (at least 100 points), box assignment (the "
      "cluster with most points in the box), `pcl::ConvexHull` footprints with an OBB, association by footprint "
      "overlap through an R*-tree with merged clouds voxel-filtered again, refinement after 5 merges keeping the "
      "largest cluster, and the likelihood over the last 30 observations with misses inside the visible area "
      "(the 2D convex hull of the frame's points).")
    w("")
    if frame:
        ref = frame["stages"]["frame"]["reference_ms"]["median"]
        c = frame["reference_components_ms"]
        st = frame["stages"]
        ref_eval = frame["maps"]["reference"]["eval"]
        w(f"How close it comes to the paper's own code: {PAPER_CODE_TIMES}. This reconstruction, in this run: "
          f"{ref:.0f} ms (outlier removal {c['outlier_removal']['median']:.0f} ms, visible-area hull "
          f"{c['visible_area_hull']['median']:.0f} ms, clustering {st['segmentation']['reference_ms']['median']:.0f} "
          f"ms, voxel grid {c['voxel_grid']['median']:.0f} ms, all RANSAC planes {c['planes']['median']:.0f} ms, "
          f"association {st['association']['reference_ms']['median']:.0f} ms). Where it is cheaper than the paper's "
          "code, the ratio reference / ours understates ours' speed-up over the paper's code.")
        if ref_eval:
            w("")
            w(f"Its map scores TP {ref_eval['tp']}/{ref_eval['gt']}, FP {ref_eval['fp']} here ({frame['frames']} "
              f"frames); {PAPER_CODE_MAP}. It reproduces the components and their cost, not the paper's code's "
              "exact behaviour (which is not available here): e.g. its table planes take every point within the "
              "2 cm band, books and a chair's backrest at table height included, and an object hidden behind another "
              "counts a miss.")
        w("")
    w("It leaves out semmap's changes (per-voxel evidence, one-to-one assignment and object pieces, plane pieces, "
      "floor search among low points, the occlusion test, split-off parts kept, label groups) and anything the "
      "paper's code does outside the pipeline (ROS message conversion, transform lookups, visualisation). Where "
      "the paper gives no value (RANSAC band and draws, cluster tolerance, sensor range) it uses semmap's "
      "defaults, so those stages do the same amount of work in both.")
    print("\n".join(md))


if __name__ == "__main__":
    main()
