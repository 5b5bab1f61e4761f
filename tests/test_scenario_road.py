"""Road friction map: Burckhardt peaks, segments, split, checkerboard, errors."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from co_sim.road import (
    BURCKHARDT,
    SURFACE_IDS,
    TIRE_MODELS,
    Checkerboard,
    RoadError,
    RoadMap,
    Segment,
    burckhardt_peak,
    road_from_dict,
)


@pytest.mark.parametrize("surface", list(BURCKHARDT))
def test_burckhardt_peak_matches_numeric_maximum(surface):
    c1, c2, c3 = BURCKHARDT[surface]
    r = minimize_scalar(lambda s: -(c1 * (1 - np.exp(-c2 * s)) - c3 * s), bounds=(0, 1), method="bounded",
                        options={"xatol": 1e-10})
    mu, s = burckhardt_peak(surface)
    assert mu == pytest.approx(-r.fun, rel=1e-8)
    assert s == pytest.approx(r.x, abs=1e-5)


def test_published_table_values():
    # Kiencke/Nielsen dry asphalt peak about 1.17 at about 17 % slip
    mu, s = burckhardt_peak("dry_asphalt")
    assert mu == pytest.approx(1.17, abs=0.005)
    assert s == pytest.approx(0.17, abs=0.005)
    assert SURFACE_IDS["dry_asphalt"] == 1 and SURFACE_IDS["ice"] == 7
    assert TIRE_MODELS == {"mf": 1, "burckhardt": 2, "nn": 3}


def test_segments_map_positions_to_scales():
    road = RoadMap(segments=(Segment(0.0, "dry_asphalt", "dry_asphalt"), Segment(20.0, "snow", "snow"),
                             Segment(50.0, 0.5, 0.5)))
    c = road.compile(TIRE_MODELS["mf"])
    snow = 0.19003794253652348 / 1.170019928847359  # peak ratio (values checked above)
    x = np.array([-1.0, 0.0, 19.999, 20.0, 49.0, 50.0, 1e3])
    y = np.zeros_like(x)
    np.testing.assert_allclose(c.mu(x, y), [1.0, 1.0, 1.0, snow, snow, 0.5, 0.5], rtol=1e-6)
    assert not c.uniform


def test_burckhardt_reference_is_the_grippiest_surface_and_scales_relative_to_it():
    road = RoadMap(segments=(Segment(0.0, "wet_asphalt", "wet_asphalt"), Segment(10.0, "dry_asphalt", "ice")))
    c = road.compile(TIRE_MODELS["burckhardt"])
    assert c.reference == "dry_asphalt"
    dry, wet = burckhardt_peak("dry_asphalt")[0], burckhardt_peak("wet_asphalt")[0]
    got = c.mu(np.array([5.0, 15.0, 15.0]), np.array([0.6, 0.6, -0.6]))
    np.testing.assert_allclose(got, [wet / dry, 1.0, 0.05 / dry], rtol=1e-9)
    assert c.left.max() <= 1.0 and c.right.max() <= 1.0
    # explicit reference
    cw = road.compile(TIRE_MODELS["burckhardt"], "wet_asphalt")
    np.testing.assert_allclose(cw.mu(np.array([5.0, 15.0]), np.array([0.0, 0.0])), [1.0, dry / wet])


def test_split_left_is_positive_y():
    road = RoadMap(segments=(Segment(0.0, "dry_asphalt", 0.2),))
    c = road.compile(TIRE_MODELS["mf"])
    np.testing.assert_allclose(c.mu(np.zeros(4), np.array([0.61, -0.61, 0.6, -0.6])), [1, 0.2, 1, 0.2])


def test_checkerboard_pattern():
    road = RoadMap(segments=(), checkerboard=Checkerboard(5.0, 1.0, 0.3, split=True))
    c = road.compile(TIRE_MODELS["mf"])
    x = np.array([0.1, 4.9, 5.1, 9.9, 10.1, 0.1, 5.1, -0.1])
    y = np.array([1, 1, 1, 1, 1, -1, -1, 1.0])
    np.testing.assert_allclose(c.mu(x, y), [1, 1, 0.3, 0.3, 1, 0.3, 1, 0.3])
    c2 = RoadMap(segments=(), checkerboard=Checkerboard(5.0, 1.0, 0.3, split=False)).compile(1)
    np.testing.assert_allclose(c2.mu(np.array([0.1, 0.1]), np.array([1.0, -1.0])), [1, 1])


def test_uniform_detection():
    assert RoadMap().compile(1).uniform
    assert RoadMap(segments=(Segment(0, "snow", "snow"), Segment(9, "snow", "snow"))).compile(1).uniform
    assert not RoadMap(segments=(Segment(0, "snow", "ice"),)).compile(1).uniform


def test_road_from_dict_and_errors():
    road, ref = road_from_dict({"segments": [{"start": 0, "surface": "snow"}, {"start": 5, "left": 0.4,
                                                                              "right": "ice"}]})
    assert ref is None and road.segments[1] == Segment(5.0, 0.4, "ice")
    with pytest.raises(RoadError, match=r"road.segments\[0\].surface: unknown surface 'snw'; allowed: dry_asphalt"):
        road_from_dict({"segments": [{"surface": "snw"}]})
    with pytest.raises(RoadError, match="out of range"):
        road_from_dict({"segments": [{"surface": 7.0}]})
    with pytest.raises(RoadError, match="must increase"):
        road_from_dict({"segments": [{"start": 0, "surface": "snow"}, {"start": 0, "surface": "ice"}]})
    with pytest.raises(RoadError, match="either surface, or left and right"):
        road_from_dict({"segments": [{"surface": "snow", "left": "ice"}]})
    with pytest.raises(RoadError, match="missing surface"):
        road_from_dict({"segments": [{"start": 0, "left": "ice"}]})
    with pytest.raises(RoadError, match="checkerboard.length"):
        road_from_dict({"checkerboard": {"length": 0, "surfaces": ["snow", "ice"]}})
    with pytest.raises(RoadError, match="reference"):
        road_from_dict({"reference": "mud"})


def test_road_errors_carry_key_and_reason_apart():
    # the scenario loader reports e.key and e.reason; a reason holding ':' or ']' stays whole
    with pytest.raises(RoadError) as e:
        road_from_dict({"segments": [{"start": 0, "surface": "snow"}, {"start": 5, "left": "mud", "right": 0.4}]})
    assert e.value.key == "road.segments[1].left"
    assert e.value.reason == f"unknown surface 'mud'; allowed: {', '.join(BURCKHARDT)}"
    with pytest.raises(RoadError) as e:
        RoadMap(segments=(), checkerboard=Checkerboard(0.0, "snow", "ice"))
    assert (e.value.key, e.value.reason) == ("road.checkerboard.length", "must be > 0")


@pytest.mark.parametrize("road", [
    RoadMap(segments=(Segment(0.0, "dry_asphalt", "snow"), Segment(15.0, 0.4, "ice"), Segment(30.0, 1.0, 1.0))),
    RoadMap(segments=(), checkerboard=Checkerboard(5.0, "dry_asphalt", "snow", split=True, start=1.0)),
    RoadMap(segments=(), checkerboard=Checkerboard(2.5, 0.9, 0.2, split=False)),
], ids=["segments", "checkerboard", "checkerboard-nosplit"])
def test_per_step_updater_matches_the_vectorised_map(road):
    """The master's per-step road update (plain Python on the record buffer) equals road.mu()."""
    c = road.compile(TIRE_MODELS["burckhardt"])
    rng = np.random.default_rng(3)
    rec = np.zeros((50, 12))
    rec[:, 0:4] = rng.uniform(-5, 45, (50, 4))
    rec[:, 4:8] = rng.uniform(-1, 1, (50, 4))
    upd = c.updater(memoryview(rec).cast("B").cast("d"), 12, [0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11])
    for k in range(50):
        upd(k)
    np.testing.assert_array_equal(rec[:, 8:12], c.mu(rec[:, 0:4], rec[:, 4:8]))
