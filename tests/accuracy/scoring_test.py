"""Unit tests of the scoring rule: known detections give known numbers."""

import math
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scoring  # noqa: E402

TRUTH = [
    {"id": "A", "position": [0.0, 0.0], "orientation_deg": 90, "level_db": 78.0, "ref_distance": 0.05},
    {"id": "B", "position": [4.0, 0.0], "orientation_deg": 350, "level_db": 65.0, "ref_distance": 1.0},
]


def detection(x, y, level, direction=None, sectors=None):
    return {"x": x, "y": y, "level_db": level, "direction_deg": direction, "sectors": sectors or []}


class DoaErrorTest(unittest.TestCase):
    def test_the_nearest_peak_to_each_source_in_range(self):
        truth = [{"position": [2.0, 0.0]}, {"position": [0.0, 2.0], "active": [[10, None]]},
                 {"position": [20.0, 0.0]}]  # out of range
        rows = [(0.0, 0.0, 0.0, 0.0, "music", [5.0, 200.0]),     # A at 0 deg: 5 off; B not yet on
                (12.0, 0.0, 0.0, 90.0, "music", [-88.0, 1.0]),   # facing +y: A at -90 (2 off), B at 0 (1 off)
                (12.0, 0.0, 0.0, 90.0, "srp", []),               # no peak: 180 off, for A and B
                ]
        r = scoring.doa_errors(rows, truth)
        self.assertEqual(r["music"]["pairs"], 3)
        self.assertAlmostEqual(r["music"]["median_deg"], 2.0)
        self.assertAlmostEqual(r["music"]["p90_deg"], 5.0)
        self.assertEqual(r["music"]["within_10deg"], 1.0)
        self.assertEqual((r["srp"]["pairs"], r["srp"]["median_deg"], r["srp"]["within_10deg"]), (2, 180.0, 0.0))

    def test_parses_the_agents_csv(self):
        csv = "seq,t,x,y,theta_deg,method,peaks_deg\n1,0.1000,1.0,2.0,90.0,music,10.50;-20.00\n1,0.1000,1.0,2.0,90.0,srp,\n"
        self.assertEqual(scoring.parse_frames_csv(csv),
                         [(0.1, 1.0, 2.0, 90.0, "music", [10.5, -20.0]), (0.1, 1.0, 2.0, 90.0, "srp", [])])


class ScoringTest(unittest.TestCase):
    def test_exact_detections_score_zero_error(self):
        r = scoring.score_run([detection(0, 0, 52.0, 90), detection(4, 0, 65.0, 10)], TRUTH)
        self.assertEqual((r["detected"], r["false_positives"], r["false_positives_top_n"]), (2, 0, 0))
        self.assertEqual(r["mean_error_m"], 0.0)
        self.assertAlmostEqual(r["sources"][0]["level_error_db"], 52.0 - (78.0 - 26.0206), places=3)
        self.assertAlmostEqual(r["sources"][1]["direction_error_deg"], 20.0)  # across 0/360

    def test_errors_are_distances_and_the_far_detection_is_a_false_positive(self):
        dets = [detection(0.3, 0.4, 60), detection(2.0, 0.0, 59), detection(4.0, 0.6, 58)]
        r = scoring.score_run(dets, TRUTH)
        self.assertEqual(r["detected"], 2)
        self.assertAlmostEqual(r["mean_error_m"], 0.55)
        self.assertAlmostEqual(r["max_error_m"], 0.6)
        self.assertAlmostEqual(r["rms_error_m"], math.sqrt((0.25 + 0.36) / 2))
        self.assertEqual(r["false_positives"], 1)
        self.assertEqual(r["false_positives_top_n"], 1)  # the top 2 hold the one at x = 2
        self.assertEqual(r["sources"][1]["rank"], 3)

    def test_beyond_one_metre_is_a_miss(self):
        r = scoring.score_run([detection(0, 1.01, 60)], TRUTH)
        self.assertEqual((r["detected"], r["false_positives"]), (0, 1))
        self.assertEqual(r["detection_rate"], 0.0)
        self.assertIsNone(r["mean_error_m"])

    def test_each_true_source_is_used_once_nearest_first(self):
        r = scoring.score_run([detection(0.5, 0, 60), detection(0.1, 0, 59)], TRUTH[:1])
        self.assertAlmostEqual(r["sources"][0]["error_m"], 0.1)
        self.assertEqual(r["false_positives"], 1)

    def test_front_sector_observed_from_the_sectors(self):
        sectors = [{"from_deg": -30 + 60 * k, "to_deg": 30 + 60 * k, "count": 5 if k == 0 else 0} for k in range(6)]
        self.assertTrue(scoring.sector_observed({"sectors": sectors}, 350))
        self.assertFalse(scoring.sector_observed({"sectors": sectors}, 90))
        self.assertIsNone(scoring.sector_observed({"sectors": []}, 90))

    def test_only_a_directional_source_has_a_direction_to_find(self):
        self.assertFalse(scoring.has_main_direction({}))
        self.assertFalse(scoring.has_main_direction({"directivity": "omni"}))
        self.assertTrue(scoring.has_main_direction({"directivity": "cardioid"}))
        self.assertTrue(scoring.has_main_direction({"directivity": {"pattern": [1.0, 0.5, 0.2]}}))
        self.assertFalse(scoring.has_main_direction({"directivity": {"pattern": [0.7, 0.7]}}))

    def test_active_sources_follow_the_intervals(self):
        scenario = {"sources": [{"active": [[0, None]]}, {"active": [[50, 60]]}, {"active": [[5, 8]]}]}
        self.assertEqual(len(scoring.active_sources(scenario, 40)), 2)

    def test_mean_std(self):
        self.assertEqual(scoring.mean_std([1.0, 3.0, None]), (2.0, 1.0))
        self.assertEqual(scoring.mean_std([]), (None, None))


if __name__ == "__main__":
    unittest.main()
