"""Scores detected sources against a scenario's truth, by the rule of
robot_agent/scenarios/FORMAT.md: each detection (strongest first) is matched
greedily by distance to the nearest true source active in the run, each true
source used once, within 1.0 m; an unmatched true source is a miss, an
unmatched detection a false positive. Pure functions, no I/O."""

import math

MATCH_RADIUS_M = 1.0


def active_sources(scenario, duration_s):
    """The true sources active at some time in [0, duration_s]."""
    out = []
    for s in scenario["sources"]:
        for start, end in s.get("active", [[0, None]]):
            if start < duration_s and (end is None or end > 0):
                out.append(s)
                break
    return out


def level_at_1m_db(source):
    """The truth's on-axis level re 1 m (level_db is at ref_distance)."""
    return source["level_db"] + 20.0 * math.log10(source.get("ref_distance", 1.0))


def angle_difference_deg(a, b):
    """|a - b| wrapped to [0, 180]."""
    d = (a - b) % 360.0
    return min(d, 360.0 - d)


def sector_observed(detection, direction_deg):
    """Whether the detection's sector holding `direction_deg` was observed
    (None when the detection carries no sectors)."""
    sectors = detection.get("sectors") or []
    for sector in sectors:
        width = (sector["to_deg"] - sector["from_deg"]) % 360.0 or 360.0
        if (direction_deg - sector["from_deg"]) % 360.0 < width:
            return sector["count"] > 0
    return None


def segment_distance(p, a, b):
    """The distance from point p to the segment a-b (2-D)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def wall_distance_m(scenario, position):
    """The distance from a point to the nearest wall's surface (its centre
    line less half its thickness), over every wall of the world, boxes
    included; infinity in a world without walls."""
    best = math.inf
    for wall in scenario.get("world", {}).get("walls", []):
        points = wall["points"]
        pairs = list(zip(points, points[1:])) + ([(points[-1], points[0])] if wall.get("closed") else [])
        for a, b in pairs:
            best = min(best, max(0.0, segment_distance(position, a, b) - 0.5 * wall.get("thickness", 0.0)))
    return best


def has_main_direction(source):
    """Whether a true source radiates more one way than another, so that
    its orientation_deg is a direction to find (FORMAT.md: omni, cardioid,
    supercardioid or a pattern of gains; a missing directivity is omni)."""
    directivity = source.get("directivity", "omni")
    if isinstance(directivity, str):
        return directivity != "omni"
    gains = directivity.get("pattern") or []
    return bool(gains) and max(gains) > min(gains)


def match(detections, truth):
    """Greedy matching: list of (detection index, truth index, distance)."""
    pairs = sorted((math.hypot(d["x"] - t["position"][0], d["y"] - t["position"][1]), i, j)
                   for i, d in enumerate(detections) for j, t in enumerate(truth))
    used_d, used_t, out = set(), set(), []
    for dist, i, j in pairs:
        if dist > MATCH_RADIUS_M or i in used_d or j in used_t:
            continue
        used_d.add(i)
        used_t.add(j)
        out.append((i, j, dist))
    return sorted(out, key=lambda p: p[1])


def score_run(detections, truth):
    """Scores one run. `detections`: REST sources, strongest first; `truth`:
    the active true sources. Also scores the top N (N = len(truth)) alone,
    the paper's "no false positive among the N strongest"."""
    top = detections[:len(truth)]
    pairs = match(detections, truth)
    top_pairs = match(top, truth)
    per_source = []
    for j, t in enumerate(truth):
        row = {"id": t.get("id", str(j)), "truth": t["position"], "detected": False}
        hit = next((p for p in pairs if p[1] == j), None)
        if hit:
            d = detections[hit[0]]
            row.update(detected=True, x=d["x"], y=d["y"], error_m=hit[2], rank=hit[0] + 1)
            if d.get("level_db") is not None:
                row["level_error_db"] = d["level_db"] - level_at_1m_db(t)
            if d.get("direction_deg") is not None:
                row["direction_deg"] = d["direction_deg"]
                row["direction_error_deg"] = angle_difference_deg(d["direction_deg"], t["orientation_deg"])
            row["front_observed"] = sector_observed(d, t["orientation_deg"])
        per_source.append(row)
    errors = [r["error_m"] for r in per_source if r["detected"]]
    return {
        "true_sources": len(truth),
        "detected": len(errors),
        "detection_rate": len(errors) / len(truth) if truth else 1.0,
        "false_positives": len(detections) - len(pairs),
        "false_positives_top_n": len(top) - len(top_pairs),
        "mean_error_m": sum(errors) / len(errors) if errors else None,
        "rms_error_m": math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None,
        "max_error_m": max(errors) if errors else None,
        "sources": per_source,
    }


def mean_std(values):
    values = [v for v in values if v is not None]
    if not values:
        return None, None
    m = sum(values) / len(values)
    return m, math.sqrt(sum((v - m) ** 2 for v in values) / len(values))


def source_active_at(source, t_s):
    return any(start <= t_s and (end is None or t_s < end) for start, end in source.get("active", [[0, None]]))


def doa_errors(rows, truth, max_range_m=5.0):
    """How well the audio scans point at the sources: for every scan and
    every true source active then within `max_range_m` of the robot, the
    angle from the scan's nearest peak to the source's bearing (from the
    robot's pose estimate: its error is the localisation's, reported beside).
    `rows`: (t_s, x, y, theta_deg, method, [peak azimuths, robot frame, deg]).
    Per method: the number of such pairs, the median and 90th-percentile
    error, and the share with a peak within 10 degrees; a scan without
    peaks counts as 180 degrees off."""
    per_method = {}
    for t_s, x, y, theta_deg, method, peaks in rows:
        for source in truth:
            sx, sy = source["position"]
            if math.hypot(sx - x, sy - y) > max_range_m or not source_active_at(source, t_s):
                continue
            bearing = math.degrees(math.atan2(sy - y, sx - x)) - theta_deg
            error = min((angle_difference_deg(p, bearing) for p in peaks), default=180.0)
            per_method.setdefault(method, []).append(error)
    out = {}
    for method, errors in sorted(per_method.items()):
        errors.sort()
        out[method] = {
            "pairs": len(errors),
            "median_deg": errors[len(errors) // 2],
            "p90_deg": errors[min(len(errors) - 1, int(math.ceil(0.9 * len(errors))) - 1)],
            "within_10deg": sum(1 for e in errors if e <= 10.0) / len(errors),
        }
    return out


def parse_frames_csv(text):
    """`sonomap-agent frames FILE --csv` into doa_errors' rows."""
    rows = []
    for line in text.splitlines()[1:]:
        seq, t, x, y, theta, method, peaks = line.split(",", 6)
        rows.append((float(t), float(x), float(y), float(theta), method,
                     [float(p) for p in peaks.split(";") if p]))
    return rows
