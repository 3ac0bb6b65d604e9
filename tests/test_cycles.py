"""Driving cycles: the NEDC built from its segment table, shipped traces, user CSV validation."""

import numpy as np
import pytest

from evpipe.scenarios import cycles
from evpipe.scenarios.cycles import Cycle, CycleError

ECE_DURATION_S = 195
EUDC_DURATION_S = 400

# Reference figures: NEDC total and EUDC from the regulation's table (UNECE R83/R101); the per-ECE
# distance follows from them, (11.013 - 6.9549) / 4 = 1.0145 km (the regulation rounds it to 1.013).
NEDC_KM = 11.013
EUDC_KM = 6.9549
ECE_KM = 1.0145

# /work/shared/data/cycles/README.md: duration s, distance km, top speed km/h.
SHIPPED = {
    "wltc3b": (1800, 23.266, 131.3),
    "udds": (1369, 11.99, 91.3),
    "hwfet": (765, 16.51, 96.4),
    "us06": (600, 12.89, 129.2),
}


def _segment_cycle(segments):
    return Cycle("part", *cycles.expand_segments(segments))


def test_nedc_samples_duration_distance_top_speed():
    nedc = cycles.nedc()
    assert nedc.time_s.size == 1181
    np.testing.assert_array_equal(np.diff(nedc.time_s), 1.0)
    assert nedc.duration_s == 1180
    assert nedc.distance_m / 1000 == pytest.approx(11.01, abs=0.05)
    assert nedc.distance_m / 1000 == pytest.approx(NEDC_KM, abs=0.005)
    assert nedc.max_speed_mps * 3.6 == pytest.approx(120.0)


def test_nedc_parts_match_regulation_distances():
    ece = _segment_cycle(cycles.ECE15_SEGMENTS)
    eudc = _segment_cycle(cycles.EUDC_SEGMENTS)
    assert ece.duration_s == ECE_DURATION_S
    assert eudc.duration_s == EUDC_DURATION_S
    assert ece.distance_m / 1000 == pytest.approx(ECE_KM, abs=0.0005)
    assert eudc.distance_m / 1000 == pytest.approx(EUDC_KM, abs=0.0005)
    assert ece.max_speed_mps * 3.6 == pytest.approx(50.0)


def test_nedc_is_four_identical_ece_then_eudc():
    speed_kmh = cycles.nedc().speed_mps * 3.6
    ece_kmh = _segment_cycle(cycles.ECE15_SEGMENTS).speed_mps * 3.6
    eudc_kmh = _segment_cycle(cycles.EUDC_SEGMENTS).speed_mps * 3.6
    for k in range(4):
        start = k * ECE_DURATION_S
        np.testing.assert_allclose(speed_kmh[start : start + ECE_DURATION_S + 1], ece_kmh)
    np.testing.assert_allclose(speed_kmh[4 * ECE_DURATION_S :], eudc_kmh)


@pytest.mark.parametrize("repetition", range(4))
def test_nedc_ece_gear_change_35_to_32_kmh(repetition):
    speed_kmh = cycles.nedc().speed_mps * 3.6
    start = repetition * ECE_DURATION_S
    np.testing.assert_allclose(speed_kmh[start + 163 : start + 177], 35.0)
    assert speed_kmh[start + 176] == pytest.approx(35.0)
    assert speed_kmh[start + 178] == pytest.approx(32.0)
    assert speed_kmh[start + 177] == pytest.approx(33.5)


def test_nedc_eudc_top_cruise_and_final_idle():
    speed_kmh = cycles.nedc().speed_mps * 3.6
    eudc_start = 4 * ECE_DURATION_S
    np.testing.assert_allclose(speed_kmh[eudc_start + 336 : eudc_start + 347], 120.0)
    np.testing.assert_allclose(speed_kmh[-21:], 0.0)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_cycles_match_source_table(name):
    duration_s, distance_km, top_kmh = SHIPPED[name]
    cycle = cycles.load(name)
    assert cycle.name == name
    assert cycle.duration_s == pytest.approx(duration_s, rel=0.005)
    assert cycle.distance_m / 1000 == pytest.approx(distance_km, rel=0.005)
    assert cycle.max_speed_mps * 3.6 == pytest.approx(top_kmh, rel=0.005)
    assert cycle.speed_mps[0] == 0 and cycle.speed_mps[-1] == 0


def test_load_covers_every_cycle_name():
    assert [cycles.load(name).name for name in cycles.CYCLE_NAMES] == list(cycles.CYCLE_NAMES)


def test_load_unknown_name_lists_allowed():
    with pytest.raises(CycleError) as err:
        cycles.load("ftp75")
    assert str(err.value) == (
        "scenario cycle 'ftp75': unknown cycle; allowed: nedc, wltc3b, udds, hwfet, us06"
    )


def test_cycle_arrays_are_read_only():
    with pytest.raises(ValueError):
        cycles.nedc().speed_mps[0] = 1.0


def test_cycle_constructor_validates():
    with pytest.raises(CycleError, match="cycle 'x': speed_mps must be >= 0"):
        Cycle("x", np.array([0.0, 1.0]), np.array([0.0, -1.0]))
    with pytest.raises(CycleError, match="equal length"):
        Cycle("x", np.array([0.0, 1.0]), np.array([0.0]))


def _write(tmp_path, text):
    path = tmp_path / "trace.csv"
    path.write_text(text)
    return path


def test_load_csv_speed_mps(tmp_path):
    cycle = cycles.load_csv(_write(tmp_path, "time_s,speed_mps,grade\n0,0,0\n1,2.5,0\n3,0,0\n"))
    assert cycle.name == "csv"
    np.testing.assert_array_equal(cycle.time_s, [0, 1, 3])
    np.testing.assert_array_equal(cycle.speed_mps, [0, 2.5, 0])
    assert cycle.distance_m == pytest.approx(0.5 * 2.5 * 3)


def test_load_csv_converts_speed_kmh(tmp_path):
    cycle = cycles.load_csv(_write(tmp_path, "time_s, speed_kmh\n0, 0\n10, 36\n20, 72\n"))
    np.testing.assert_allclose(cycle.speed_mps, [0.0, 10.0, 20.0])
    assert cycle.max_speed_mps == pytest.approx(20.0)


def test_load_csv_roundtrips_a_shipped_trace(tmp_path):
    udds = cycles.load("udds")
    speed_kmh = (udds.speed_mps * 3.6).tolist()
    rows = "".join(f"{t:g},{v!r}\n" for t, v in zip(udds.time_s, speed_kmh, strict=True))
    cycle = cycles.load_csv(_write(tmp_path, "time_s,speed_kmh\n" + rows))
    np.testing.assert_allclose(cycle.speed_mps, udds.speed_mps, rtol=1e-12)


def test_load_csv_missing_file(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(CycleError) as err:
        cycles.load_csv(path)
    assert str(err.value) == f"csv cycle '{path}': file not found"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "file is empty"),
        ("t,v\n0,0\n1,1\n", "needs column time_s and exactly one of speed_mps, speed_kmh"),
        ("time_s,speed\n0,0\n1,1\n", "found: time_s, speed"),
        ("speed_mps\n0\n1\n", "needs column time_s"),
        ("time_s,speed_mps,speed_kmh\n0,0,0\n1,1,3.6\n", "exactly one of speed_mps, speed_kmh"),
        ("time_s,speed_mps\n0,0\n1,abc\n", "column speed_mps must hold finite numbers"),
        (
            "time_s,speed_mps\n0,0\n,1\n",
            "column time_s must hold finite numbers, found '' at line 3",
        ),
        ("time_s,speed_mps\n0,0\n1,nan\n", "column speed_mps must hold finite numbers"),
        ("time_s,speed_mps\n0,0\n1,inf\n", "column speed_mps must hold finite numbers"),
        ("time_s,speed_mps\n", "needs at least 2 samples, found 0"),
        ("time_s,speed_mps\n0,0\n", "needs at least 2 samples, found 1"),
        ("time_s,speed_mps\n5,0\n6,1\n", "time_s must start at 0, found 5 at line 2"),
        ("time_s,speed_mps\n-1,0\n0,1\n", "time_s must start at 0, found -1"),
        ("time_s,speed_mps\n0,0\n1,1\n1,2\n", "strictly increasing, found 1 after 1 at line 4"),
        ("time_s,speed_mps\n0,0\n2,1\n1,2\n", "strictly increasing, found 1 after 2 at line 4"),
        ("time_s,speed_mps\n0,0\n1,-0.5\n", "speed_mps must be >= 0, found -0.5 at line 3"),
        ("time_s,speed_kmh\n0,0\n1,-3\n", "speed_kmh must be >= 0, found -3 at line 3"),
    ],
)
def test_load_csv_rejects_bad_traces(tmp_path, text, problem):
    path = _write(tmp_path, text)
    with pytest.raises(CycleError) as err:
        cycles.load_csv(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"csv cycle '{path}': ")
    assert problem in message


def test_load_csv_rejects_binary_file(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_bytes(b"\xff\xfe\x00\x81\x82\n\x00\xff")
    with pytest.raises(CycleError) as err:
        cycles.load_csv(path)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith(f"csv cycle '{path}': ")
